"""The A1 environments in MJX: the shared base (`base.A1Env`), the tasks' envs (`gait.GaitEnv`,
`backflip.BackflipEnv`) and the training wrappers (`wrappers.RandomizedVmap`).

Each env's configuration is a plain dataclass on `base.A1EnvConfig` (the fields every task shares:
scene, time steps, history, contacts, reward, noise, randomization) whose fields carry one-line
docstrings (units in brackets), so that a Hydra/OmegaConf structured config can embed it. The factory by task name,
``make(name, reference=..., **overrides)``, is the task registry's: `vian_jax.learn.tasks.make`.
"""

from __future__ import annotations

from vian_jax.sim.envs import base
from vian_jax.sim.envs.backflip import BackflipConfig, BackflipEnv
from vian_jax.sim.envs.base import A1Env, A1EnvConfig
from vian_jax.sim.envs.gait import GaitConfig, GaitEnv

__all__ = ["A1Env", "A1EnvConfig", "BackflipConfig", "BackflipEnv", "GaitConfig", "GaitEnv", "base"]
