"""Learning and evaluation: training, the run folder, evaluation, export, video, for every task
(each task's own parts are in its folder, `vian_jax/tasks/<task>/`, read through `vian_jax.tasks`).

* `runs`: a run folder's parts (config, clip, reference, env, policy), below every command.
* `train` (``python -m vian_jax.train``), with `ppo` (Brax PPO), `checkpoints` (its orbax
  checkpoints with their checksum manifests), `selection` (the policy kept), `distributed`, `rundir`
  (the folder's lock and atomic writes), `timing` and `training_plots`; `sweep` (``python -m
  vian_jax.sweep``, and Hydra's multirun through hydra_plugins/vian_jax_launcher: several trainings at
  once and their seed table).
* `evaluate` (``python -m vian_jax.evaluate``), with `sim2sim` (the deployed controller in the MuJoCo C engine;
  the batched MJX trials are `vian_jax.sim.rollout`).
* `policy` and `export` (the parameters, the NumPy and ONNX policies, the controller's file set),
  `video` and `play`.

This stage reads the simulation and the motion; neither of them reads it.
"""

from vian_jax._lazy import lazy_attributes

MODULES = ("runs", "train", "ppo", "checkpoints", "distributed", "rundir", "timing", "training_plots", "evaluate",
           "sim2sim", "policy", "export", "video", "play", "selection", "sweep")
NAMES = {"run": "train"}
__getattr__, __dir__ = lazy_attributes(__name__, MODULES, NAMES)
__all__ = [*MODULES, *NAMES]
