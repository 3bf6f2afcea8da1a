"""Simulation: the A1 in MJX and MuJoCo, its environments, and the controller that runs on the robot.

* `robot`: the MJCF model's loaders, the scene registry (`robot.scenes`: what `env.scene` names),
  constants (names, gains, limits, timing) and leg kinematics.
* `envs`: the MJX environments (`envs.base.A1Env`; the tasks' `envs.gait`, `envs.backflip`) and the
  training wrappers (`envs.wrappers`).
* `rewards`: the paper's reward terms; `randomize`: its Table I (domain randomization).
* `legs`: the one FK/IK definition, in both JAX and NumPy.
* `deploy`: the deployed controllers (`Controller`, `BackflipController`, found by the class name a
  run's deploy file gives: `deploy.controllers`): NumPy and onnxruntime only.

Nothing here imports the learning (`tests/test_structure.py` checks it); the envs read the
motion's `Reference`.
"""

from vian_jax._lazy import lazy_attributes

MODULES = ("robot", "envs", "rewards", "randomize", "legs", "deploy")
NAMES = {
    "A1Env": "envs", "A1EnvConfig": "envs",
    "RandomizationConfig": "randomize", "domain_randomize": "randomize",
    "Controller": "deploy", "BackflipController": "deploy", "Reading": "deploy",
}
__getattr__, __dir__ = lazy_attributes(__name__, MODULES, NAMES)
__all__ = [*MODULES, *NAMES]
