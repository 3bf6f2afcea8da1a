"""The backflip task (``task=backflip``): an aperiodic motion from the key frames of a clip
(`vian_jax.motion.keyframes`), a backward flip landed on the feet (docs/backflip.md).

* `env`: `BackflipEnv` and `BackflipConfig`, the MJX environment with its key-frame clock;
* `record`: ``TASK``, its `vian_jax.tasks.base.Task`: the key-frame reference, the evaluation
  protocol and its measures, its printed table, its deploy fields, its C-engine protocol, its player;
* `controller`: `BackflipController`, its deployed controller (NumPy and onnxruntime only);
* `command`: ``python -m vian_jax.backflip_eval`` (a run's evaluation, the open-loop check);
* ``defaults.yaml``: its Hydra defaults.

Importing this package loads nothing: its modules are imported by name (`vian_jax.tasks.REGISTRY`,
`vian_jax.sim.deploy.controller_class`).
"""
