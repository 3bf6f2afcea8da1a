"""The tasks: one folder each, registered once.

``vian_jax/tasks/<name>/`` holds everything a task is (CONTRIBUTING.md, "Adding a task"):

* ``env.py``: its MJX environment and the env's configuration dataclass (on
  `vian_jax.sim.envs.base.A1Env` and `A1EnvConfig`);
* ``record.py``: its `Task` record, ``TASK`` (`vian_jax.tasks.base`): the env, how a run's clip becomes
  its reference, its evaluation protocol and measures, its printed table, its deploy fields, its
  C-engine protocol, its player;
* ``defaults.yaml``: its Hydra defaults (``task=<name>`` selects them);
* optionally ``controller.py``, its deployed controller (NumPy and onnxruntime only), and its own
  commands (``backflip/command.py``).

:data:`NAMES` below is the one list of task names: the configuration registers each task's
defaults from it (:func:`register_defaults`), and a run's task is checked here (:func:`for_run`,
where the run is prepared). Training, evaluation, the env factory (:func:`make`,
:func:`default_config`), export, the C-engine evaluation and the `--help` page read a run's task
from :data:`REGISTRY` only. Importing this module loads no JAX: a record is imported when it is
first read, so that the deployed controller and the `--help` pages stay light.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, MutableMapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from vian_jax.tasks.base import Task

#: The registered tasks, one line each: the folder vian_jax/tasks/<name>/ of each.
NAMES: tuple[str, ...] = (
    "gait",
    "backflip",
)
#: Where the task folders are.
TASKS_DIR = Path(__file__).resolve().parent


class Registry(MutableMapping):
    """task name -> `Task`, each folder's ``record.TASK`` imported when first read. An entry set here
    (a test's own task) is used as it is."""

    def __init__(self, names: tuple[str, ...]):
        self._names = list(names)
        self._records: dict[str, Any] = {}

    def __getitem__(self, name: str) -> Any:
        if name not in self._records:
            if name not in self._names:
                raise KeyError(name)
            self._records[name] = importlib.import_module(f"{__name__}.{name}.record").TASK
        return self._records[name]

    def __setitem__(self, name: str, task: Any) -> None:
        if name not in self._names:
            self._names.append(name)
        self._records[name] = task

    def __delitem__(self, name: str) -> None:
        self._names.remove(name)
        self._records.pop(name, None)

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._names))

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._names


#: task name -> Task (:class:`Registry`).
REGISTRY = Registry(NAMES)


def defaults_path(name: str) -> Path:
    """The Hydra defaults of task ``name``: vian_jax/tasks/<name>/defaults.yaml."""
    return TASKS_DIR / name / "defaults.yaml"


def register_defaults(store: Any) -> None:
    """Stores each registered task's defaults.yaml in Hydra's ConfigStore ``store`` as option
    ``task=<name>`` (group ``task``, at the top level of the config), so that Hydra finds them in
    the task folders. A missing file is a FileNotFoundError naming it."""
    from omegaconf import OmegaConf

    for name in NAMES:
        path = defaults_path(name)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: task {name!r} is registered (vian_jax/tasks/__init__.py NAMES) but has no"
                                    " Hydra defaults; expected its defaults.yaml with task: " + name)
        store.store(group="task", name=name, node=OmegaConf.load(path), package="_global_")


def get(name: str) -> Task:
    """The task registered as ``name``; KeyError naming the registered ones otherwise."""
    if name not in REGISTRY:
        raise KeyError(f"vian_jax/tasks: unknown task {name!r}; registered: {', '.join(REGISTRY)}")
    return REGISTRY[name]


def for_run(cfg: Any) -> Task:
    """The task of the run configuration ``cfg`` (a `vian_jax.config.TrainConfig`), checked against
    it: a registered name and a reference index the task plays by; a ValueError naming the field
    and what was expected otherwise. The registry is the one list of task names: the configuration
    itself does not know them (vian_jax.config reads this registry's names for the Hydra defaults alone)."""
    if cfg.task not in REGISTRY:
        raise ValueError(f"task={cfg.task!r}: expected one of {', '.join(REGISTRY)} (vian_jax.tasks.REGISTRY)")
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
        raise TypeError(f"vian_jax/tasks make({name!r}): config must be a {cfg_cls.__name__}, got {type(cfg).__name__}")
    if overrides:
        from vian_jax.sim.envs import base as env_base

        cfg = env_base.apply_overrides(cfg, overrides, f"vian_jax/tasks make({name!r}) {cfg_cls.__name__}")
    return task.env_class(config=cfg, reference=reference)


__all__ = ["NAMES", "REGISTRY", "Registry", "TASKS_DIR", "default_config", "defaults_path", "for_run", "get", "make",
           "register_defaults"]
