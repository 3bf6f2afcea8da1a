"""The gait task (``task=gait``, the default): walk the A1 forward with the folded cycle of an animal's
gait (the motion adaptor's reference, `vian_jax.motion.reference`), the paper's task.

* `env`: `GaitEnv` and `GaitConfig`, the MJX environment (docs/env.md);
* `record`: ``TASK``, its `vian_jax.tasks.base.Task`: the reference from the run's clip, the
  evaluation protocol (10 m forward within 40 s in a corridor, Table II's measures), its printed
  table, its deploy fields, its C-engine protocol and its player;
* ``defaults.yaml``: its Hydra defaults.

Its deployed controller is the shared `vian_jax.sim.deploy.Controller`. Importing this package
loads nothing: its modules are imported by name (`vian_jax.tasks.REGISTRY`).
"""
