"""The tasks, registered once: ``REGISTRY`` maps ``task=`` to a `Task` (env, config, reference,
evaluation protocol, table).

A task is one module here, `vian_jax/learn/tasks/<name>.py`, whose ``TASK`` names its env class and
config class (in `vian_jax/sim/envs/<name>.py`), how a run's clip becomes its reference, its
evaluation protocol and measures, and its printed table; plus its Hydra defaults in
`vian_jax/conf/task/<name>.yaml`. Adding one is that module, that file and one line below.
Training (vian_jax.learn.runs, vian_jax.learn.train), evaluation (vian_jax.learn.evaluate), the env factory
(vian_jax.sim.envs.make) and the `--help` page read a run's task from here only.
"""

from __future__ import annotations

from vian_jax.learn.tasks import backflip, gait
from vian_jax.learn.tasks.base import Task

#: task name -> Task.
REGISTRY: dict[str, Task] = {
    "gait": gait.TASK,
    "backflip": backflip.TASK,
}
#: Registered task names.
NAMES: tuple[str, ...] = tuple(REGISTRY)


def get(name: str) -> Task:
    """The task registered as ``name``; KeyError naming the registered ones otherwise."""
    if name not in REGISTRY:
        raise KeyError(f"vian_jax/learn/tasks: unknown task {name!r}; registered: {', '.join(REGISTRY)}")
    return REGISTRY[name]


__all__ = ["NAMES", "REGISTRY", "Task", "get"]
