"""What the A1 environments in MJX share: the base (`base.A1Env`, its configuration
`base.A1EnvConfig`) and the training wrappers (`wrappers.RandomizedVmap`). Each task's env and its
config are in the task's folder (`vian_jax/tasks/<task>/env.py`: `GaitEnv`, `BackflipEnv`).

Each env's configuration is a plain dataclass on `base.A1EnvConfig` (the fields every task shares:
scene, time steps, history, contacts, reward, noise, randomization) whose fields carry one-line
docstrings (units in brackets), so that a Hydra/OmegaConf structured config can embed it. A task's
env module is read by its task record only (`vian_jax/tasks/<task>/record.py`); the factory by task
name, ``make(name, reference=..., **overrides)``, is the task registry's: `vian_jax.tasks.make`.
"""

from __future__ import annotations

from vian_jax.sim.envs import base
from vian_jax.sim.envs.base import A1Env, A1EnvConfig

__all__ = ["A1Env", "A1EnvConfig", "base"]
