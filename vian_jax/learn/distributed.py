"""Multi-host training through JAX's own distributed runtime.

Every host runs the same command with its own `distributed.process_id`; process 0's
`distributed.coordinator` (host:port) must be reachable from all of them:

    python -m vian_jax.train gait=horse distributed.coordinator=10.0.0.1:1234 \\
        distributed.num_processes=2 distributed.process_id=0      # on host 0
    python -m vian_jax.train gait=horse distributed.coordinator=10.0.0.1:1234 \\
        distributed.num_processes=2 distributed.process_id=1      # on host 1

After `initialize`, `jax.devices()` lists every host's devices, Brax PPO's pmap spans all of them
(gradients averaged over the whole job), and only process 0 writes checkpoints and logs.
"""

from __future__ import annotations

import jax

from vian_jax.config import DistributedConfig


def initialize(cfg: DistributedConfig) -> bool:
    """Starts JAX's distributed runtime when `cfg.coordinator` is set; returns whether it did."""
    if cfg.coordinator is None:
        if cfg.num_processes != 1:
            raise ValueError(f"distributed.num_processes={cfg.num_processes} needs distributed.coordinator=host:port")
        return False
    if not 0 <= cfg.process_id < cfg.num_processes:
        raise ValueError(
            f"distributed.process_id={cfg.process_id}: expected 0 <= process_id < num_processes={cfg.num_processes}"
        )
    # Used only by the CPU backend (multi-process tests on CPUs); GPUs use NCCL.
    jax.config.update("jax_cpu_collectives_implementation", cfg.cpu_collectives)
    jax.distributed.initialize(
        coordinator_address=cfg.coordinator, num_processes=cfg.num_processes, process_id=cfg.process_id
    )
    return True


def is_main_process() -> bool:
    return jax.process_index() == 0
