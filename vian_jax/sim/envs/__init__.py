"""The A1 environments: ``make(name, reference=..., **overrides)``.

Each task's env class and config class are registered once, in vian_jax.learn.tasks.REGISTRY (with the
rest of the task); ``REGISTRY`` and ``NAMES`` here are read from there. The config is a plain
dataclass whose fields carry one-line docstrings (units in brackets), so that a Hydra/OmegaConf
structured config can embed it.
"""

from __future__ import annotations

from typing import Any

from vian_jax.sim.envs import base
from vian_jax.sim.envs.backflip import BackflipConfig, BackflipEnv
from vian_jax.sim.envs.gait import GaitConfig, GaitEnv


def __getattr__(name: str) -> Any:
    """``REGISTRY`` (name -> (environment class, configuration class)) and ``NAMES``, from
    vian_jax.learn.tasks (read when first asked for: the task modules import the env modules here)."""
    if name in ("REGISTRY", "NAMES"):
        from vian_jax.learn import tasks

        registry = {task.name: (task.env_class, task.config_class) for task in tasks.REGISTRY.values()}
        return registry if name == "REGISTRY" else tuple(registry)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def default_config(name: str) -> Any:
    """The default configuration object of task ``name``."""
    return _entry(name)[1]()


def make(name: str, reference: Any = None, config: Any = None, **overrides: Any) -> Any:
    """Builds task ``name`` with ``reference`` (a vian_jax.motion.reference.Reference).

    Args:
        name: one of ``NAMES`` (the registered tasks).
        reference: the motion to imitate; ``None`` uses the task's built-in demo reference.
        config: a full configuration object (the task's config class); default: its defaults.
        **overrides: fields of the configuration to change; nested configs take dicts
            (``reward={"scales": {...}}``). Unknown keys are an error.

    Returns:
        The environment (a ``brax.envs.Env``).
    """
    env_cls, cfg_cls = _entry(name)
    cfg = cfg_cls() if config is None else config
    if not isinstance(cfg, cfg_cls):
        raise TypeError(f"vian_jax/sim/envs make({name!r}): config must be a {cfg_cls.__name__}, got {type(cfg).__name__}")
    if overrides:
        cfg = base.apply_overrides(cfg, overrides, f"vian_jax/sim/envs make({name!r}) {cfg_cls.__name__}")
    return env_cls(config=cfg, reference=reference)


def _entry(name: str) -> tuple[type, type]:
    from vian_jax.learn import tasks

    if name not in tasks.REGISTRY:
        raise KeyError(f"vian_jax/sim/envs: unknown task {name!r}; registered: {', '.join(tasks.REGISTRY)}")
    task = tasks.REGISTRY[name]
    return task.env_class, task.config_class


__all__ = ["NAMES", "REGISTRY", "BackflipConfig", "BackflipEnv", "GaitConfig", "GaitEnv", "default_config", "make"]
