"""The tasks, registered once: ``REGISTRY`` maps ``task=`` to a `Task` (env, config, reference,
evaluation protocol, table). It is the one list of task names: the configuration checks a run's
task here (:func:`for_run`, where the run is prepared), and ``tests/test_structure.py`` checks that
each registered task has its Hydra defaults and no other file does.

A task is one module here, `vian_jax/learn/tasks/<name>.py`, whose ``TASK`` names its env class and
config class (in `vian_jax/sim/envs/<name>.py`, a config on `A1EnvConfig`), how a run's clip becomes
its reference, its evaluation protocol and measures, and its printed table; plus its Hydra defaults
in `vian_jax/conf/task/<name>.yaml`. Adding one is those files and one line below (CONTRIBUTING.md,
"Adding a task").
Training (vian_jax.learn.runs, vian_jax.learn.train), evaluation (vian_jax.learn.evaluate), the env
factory (:func:`make`, :func:`default_config`), export, the C-engine evaluation and the `--help` page
read a run's task from here only.
"""

from __future__ import annotations

from typing import Any

from vian_jax.learn.tasks import backflip, gait
from vian_jax.learn.tasks.base import CEngine, Task
from vian_jax.sim.envs import base as env_base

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


def for_run(cfg: Any) -> Task:
    """The task of the run configuration ``cfg`` (a `vian_jax.config.TrainConfig`), checked against
    it: a registered name and a reference index the task plays by; a ValueError naming the field
    and what was expected otherwise. The registry is the one list of task names: the configuration
    itself does not know them (vian_jax.config imports no task)."""
    if cfg.task not in REGISTRY:
        raise ValueError(f"task={cfg.task!r}: expected one of {', '.join(REGISTRY)} (vian_jax.learn.tasks.REGISTRY)")
    task = REGISTRY[cfg.task]
    fixed = task.reference_index
    if fixed is not None and cfg.reference.index not in (None, fixed):
        raise ValueError(f"reference.index={cfg.reference.index}: task={cfg.task} plays its reference by {fixed} only"
                         " (only a gait has cycles to play in time)")
    return task


def default_config(name: str) -> Any:
    """The default environment configuration of task ``name`` (its ``Task.config_class``)."""
    return get(name).config_class()


def make(name: str, reference: Any = None, config: Any = None, **overrides: Any) -> Any:
    """Builds task ``name``'s environment with ``reference`` (a vian_jax.motion.reference.Reference).

    Args:
        name: one of ``NAMES`` (the registered tasks).
        reference: the motion to imitate; ``None`` uses the task's built-in demo reference.
        config: a full configuration object (the task's config class); default: its defaults.
        **overrides: fields of the configuration to change; nested configs take dicts
            (``reward={"scales": {...}}``). Unknown keys are an error.

    Returns:
        The environment (a ``brax.envs.Env``).
    """
    task = get(name)
    cfg_cls = task.config_class
    cfg = cfg_cls() if config is None else config
    if not isinstance(cfg, cfg_cls):
        raise TypeError(f"vian_jax/learn/tasks make({name!r}): config must be a {cfg_cls.__name__}, got {type(cfg).__name__}")
    if overrides:
        cfg = env_base.apply_overrides(cfg, overrides, f"vian_jax/learn/tasks make({name!r}) {cfg_cls.__name__}")
    return task.env_class(config=cfg, reference=reference)


__all__ = ["NAMES", "REGISTRY", "CEngine", "Task", "default_config", "for_run", "get", "make"]
