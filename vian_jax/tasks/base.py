"""What a task is: one record, `Task`, naming everything the pipeline does differently per task."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


def _same_reference(ref: Any, details: Any, cfg: Any) -> Any:
    return ref


@dataclass(frozen=True)
class Task:
    """One task, registered once in :data:`vian_jax.tasks.REGISTRY` under :attr:`name`.

    The pipeline reads a run's task from here and nowhere else: training builds the reference and
    the env with it, evaluation runs its protocol and prints its table, the `--help` page lists
    its env fields. Its Hydra defaults are ``vian_jax/conf/task/<name>.yaml``.
    """

    name: str
    """The value of ``task=`` on the command line and in config.yaml."""
    env_class: type
    """The environment (a `vian_jax.envs.base.A1Env`), built as ``env_class(config=..., reference=...)``."""
    config_class: type
    """The environment's configuration dataclass (one docstring per field, units in brackets)."""
    build_reference: Callable[[Any, Any, Any], tuple[Any, Any]]
    """``(cfg, track, keypoints) -> (reference, details)``: the reference a run's clip gives, and the
    details its figures draw (`vian_jax.plots.reference_figures`)."""
    evaluate: Callable[[Any, Any, Any, Any], dict]
    """``(env, policy, cfg, num_trials) -> results``: the evaluation protocol in `env` (already the
    evaluation's env), the summary first, then ``protocol`` and the per-trial ``trials``."""
    format_table: Callable[[dict], str]
    """The printed table of an eval.json of this task."""
    index_reference: Callable[[Any, Any, Any], Any] = _same_reference
    """``(reference, details, cfg) -> reference`` the env plays, after the figures are drawn
    (default: the same reference)."""
    summary: str = ""
    """One line for the `--help` page and the docs."""
