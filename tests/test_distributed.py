"""Multi-host training through jax.distributed, as two processes on this CPU (gloo collectives)."""

import os
import socket
import subprocess
import sys
import textwrap

import pytest

from vian_jax.config import DistributedConfig
from vian_jax.learn import distributed

pytestmark = pytest.mark.slow

WORKER = textwrap.dedent(
    """
    import sys, jax, numpy as np
    from vian_jax.config import DistributedConfig, PPOConfig
    from vian_jax.learn import distributed, ppo
    port, pid = sys.argv[1], int(sys.argv[2])
    distributed.initialize(DistributedConfig(coordinator=f"127.0.0.1:{port}", num_processes=2, process_id=pid))
    from brax import envs
    assert (jax.process_count(), jax.device_count(), jax.local_device_count()) == (2, 2, 1)
    cfg = PPOConfig(num_envs=8, episode_length=20, unroll_length=4, batch_size=8, num_minibatches=2,
                    num_updates_per_batch=1, policy_hidden=[8], value_hidden=[8], num_timesteps=128, num_epochs=2)
    out = ppo.train(envs.get_environment("fast"), cfg, seed=0)
    leaves = np.concatenate([np.ravel(x) for x in jax.tree.leaves(out.params[1])])
    print("RESULT", pid, out.env_steps, repr(float(np.abs(leaves).sum())), flush=True)
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_train_one_policy():
    port = str(_free_port())
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    env.pop("XLA_FLAGS", None)
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, port, str(i)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    results = [next(l for l in out.splitlines() if l.startswith("RESULT")).split() for out, _ in outs]
    assert {r[1] for r in results} == {"0", "1"}
    assert all(r[2] == "128" for r in results)
    assert results[0][3] == results[1][3], "the two hosts ended with different parameters"


def test_config_errors():
    assert distributed.initialize(DistributedConfig()) is False
    with pytest.raises(ValueError, match="needs distributed.coordinator"):
        distributed.initialize(DistributedConfig(num_processes=2))
    with pytest.raises(ValueError, match="process_id=2"):
        distributed.initialize(DistributedConfig(coordinator="127.0.0.1:1", num_processes=2, process_id=2))
