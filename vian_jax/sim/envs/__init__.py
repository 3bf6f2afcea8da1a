"""The A1 environments in MJX: the shared base (`base.A1Env`, its configuration `base.A1EnvConfig`),
the tasks' envs (`gait.GaitEnv`, `backflip.BackflipEnv`, each with its config) and the training
wrappers (`wrappers.RandomizedVmap`).

Each env's configuration is a plain dataclass on `base.A1EnvConfig` (the fields every task shares:
scene, time steps, history, contacts, reward, noise, randomization) whose fields carry one-line
docstrings (units in brackets), so that a Hydra/OmegaConf structured config can embed it. A task's
env module is read by its task record only (`vian_jax/learn/tasks/<task>.py`); the factory by task
name, ``make(name, reference=..., **overrides)``, is the task registry's: `vian_jax.learn.tasks.make`.
"""

from __future__ import annotations

from vian_jax.sim.envs import base
from vian_jax.sim.envs.base import A1Env, A1EnvConfig

__all__ = ["A1Env", "A1EnvConfig", "base"]
