"""Simulation: the A1 in MJX and MuJoCo, its environments, and the controller that runs on the robot.

* `robot`: the MJCF model's loaders, the scene registry (`robot.scenes`: what `env.scene` names),
  constants (names, gains, limits, timing) and leg kinematics.
* `envs`: what the MJX environments share (`envs.base.A1Env`, `envs.base.A1EnvConfig`; each task's
  own env is in its folder, `vian_jax/tasks/<task>/env.py`) and the training wrappers (`envs.wrappers`).
* `rewards`: the paper's reward terms; `randomize`: its Table I (domain randomization).
* `legs`: the one FK/IK definition, in both JAX and NumPy.
* `rollout`: batched trials of an env under a policy, one randomized model each (what every task's
  evaluation runs; compiled once per program, also ahead of time: `rollout.precompile`).
* `deploy`: the deployed gait controller (`Controller`; a task's own subclass lives in its folder's
  `controller.py`, found by the "module:Class" a run's deploy file gives: `deploy.controller_class`):
  NumPy and onnxruntime only.

Nothing here imports the learning (`tests/test_structure.py` checks it); the envs read the
motion's `Reference`.
"""

from vian_jax._lazy import lazy_attributes

MODULES = ("robot", "envs", "rewards", "randomize", "legs", "rollout", "deploy")
NAMES = {
    "A1Env": "envs", "A1EnvConfig": "envs",
    "RandomizationConfig": "randomize", "domain_randomize": "randomize",
    "Controller": "deploy", "Reading": "deploy",
}
__getattr__, __dir__ = lazy_attributes(__name__, MODULES, NAMES)
__all__ = [*MODULES, *NAMES]
