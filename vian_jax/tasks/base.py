"""What a task is: one record, `Task`, naming everything the pipeline does differently per task."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


def _same_reference(ref: Any, details: Any, cfg: Any) -> Any:
    return ref


def _no_note(cfg: Any) -> str:
    return ""


def _same_env_config(env_cfg: Any, ev: Any) -> Any:
    return env_cfg


@dataclass(frozen=True)
class CEngine:
    """A task's evaluation protocol in the MuJoCo C engine, through its deployed controller.

    `vian_jax.learn.sim2sim` runs it: it builds the run's unrandomized evaluation env, samples the trials'
    models, starts one `vian_jax.learn.sim2sim.Walk` per trial (the deployed controller driving the
    full-collision model) in worker processes, and writes the results; the task says what a trial
    records and how the trials are judged.
    """

    measure: Callable[[Any, Any], Callable]
    """``(env, model) -> measure``: the env's own per-step definitions (jitted) that a trial applies to
    the C engine's state; built once per worker process (``model``: the C engine's ``MjModel``)."""
    trial: Callable[[Any, Any, Callable, int], dict]
    """``(walk, env, measure, num_steps) -> arrays``: one trial from the walk's start, its per-step
    records ``(num_steps,)`` (plain NumPy, picklable)."""
    num_steps: Callable[[Any, Any], int]
    """``(env, cfg) -> steps``: a trial's length in control periods, that of the MJX evaluation."""
    results: Callable[[dict, Any, Any, dict], dict]
    """``(trajectories, env, cfg, protocol) -> results``: from the trials' records stacked as
    (steps, trials), the summary, ``protocol`` (the shared fields given, plus the task's own) and the
    per-trial ``trials``."""


#: Where ``python -m vian_jax.play`` draws a task's reference, from the robot's trunk: to its left, world frame [m].
PLAY_SIDE_OFFSET = (0.0, 0.6, 0.0)


@dataclass(frozen=True)
class Marker:
    """One shape that ``python -m vian_jax.play`` draws into the scene: a MuJoCo user geom
    (``mujoco.mjv_initGeom``), in world coordinates."""

    kind: str
    """The geom type, ``mujoco.mjtGeom.mjGEOM_<KIND>``: "sphere", "capsule", "box", ..."""
    size: Any
    """(3,) MuJoCo's geom size: a sphere's radius first, a capsule's radius and half-length, a box's half sizes [m]."""
    pos: Any
    """(3,) the centre [m]."""
    mat: Any
    """(3, 3) world <- geom rotation (a capsule lies along its third column)."""
    rgba: Any
    """(4,) colour and opacity."""


@dataclass(frozen=True)
class Play:
    """What ``python -m vian_jax.play RUN_DIR`` draws beside the deployed controller in the MuJoCo C engine
    (`vian_jax.learn.play`), and for how long it plays by default."""

    markers: Callable[[Any, Any, Any], Callable[[Any, Any, int], list]]
    """``(run_dir, env_cfg, walk) -> markers``, once per play (``env_cfg``: the run's env configuration,
    ``walk``: its `vian_jax.learn.sim2sim.Walk`); ``markers(walk, cmd, step) -> [Marker, ...]``: the
    shapes to draw after control period ``step`` (1, 2, ...), ``cmd`` the controller's command of it."""
    seconds: Callable[[Any, Any], float]
    """``(env_cfg, walk) -> seconds``: how long it plays unless ``--seconds`` is given [s]."""


@dataclass(frozen=True)
class Task:
    """One task, registered once in :data:`vian_jax.tasks.REGISTRY` under :attr:`name`.

    The pipeline reads a run's task from here and nowhere else: training builds the reference and
    the env with it, evaluation runs its protocol and prints its table, the `--help` page lists
    its env fields. Its Hydra defaults are ``vian_jax/tasks/<name>/defaults.yaml``.
    """

    name: str
    """The value of ``task=`` on the command line and in config.yaml."""
    env_class: type
    """The environment (a `vian_jax.sim.envs.base.A1Env`), built as ``env_class(config=..., reference=...)``."""
    config_class: type
    """The environment's configuration dataclass (one docstring per field, units in brackets)."""
    build_reference: Callable[[Any, Any, Any], tuple[Any, Any]]
    """``(cfg, track, keypoints) -> (reference, details)``: the reference a run's clip gives, and the
    details its figures draw (`vian_jax.motion.plots.reference_figures`)."""
    evaluate: Callable[[Any, Any, Any, Any], dict]
    """``(env, policy, cfg, num_trials) -> results``: the evaluation protocol in `env` (already the
    evaluation's env) with the run's ``cfg.eval`` (an :attr:`eval_class`), the summary first, then
    ``protocol`` and the per-trial ``trials``."""
    format_table: Callable[[dict], str]
    """The printed table of an eval.json of this task."""
    trials_figure: Callable[[dict, Any], Any] | None = None
    """``(results, out_png) -> path or None``: a figure of an eval file's trials, written beside it
    (`vian_jax.learn.runs.write_results`); None: the task draws none."""
    index_reference: Callable[[Any, Any, Any], Any] = _same_reference
    """``(reference, details, cfg) -> reference`` the env plays, after the figures are drawn
    (default: the same reference)."""
    eval_class: type | None = None
    """The evaluation protocol's dataclass: a subclass of `vian_jax.config.EvalConfig` (the fields every
    task shares: trials, seed, randomization, policy mode, time limit) with the task's own fields (one
    docstring each, units in brackets; its ``check`` extends the shared one); None: `EvalConfig`
    itself. ``eval.KEY=VALUE`` sets them (vian_jax.learn.runs.resolved_eval)."""
    eval_env_config: Callable[[Any, Any], Any] = _same_env_config
    """``(env_cfg, ev) -> env_cfg``: the env configuration the evaluation runs in, from the run's own
    (an instance of :attr:`config_class`) and its protocol ``ev`` (an :attr:`eval_class`; default: the
    run's own env configuration)."""
    reference_index: str | None = None
    """The only way the task's reference is played (``reference.index``): cycle for a reference with
    no cycles to play in time (the backflip's key frames), also set in its Hydra defaults; None: by
    cycle or in time, as the run says (the variant's own by default)."""
    summary: str = ""
    """One line for the `--help` page and the docs."""
    deploy_spec: Callable[[Any, Any], dict] | None = None
    """``(env, cfg) -> fields`` of RUN_DIR/policy_deploy.json that the task's deployed controller reads
    beyond the shared ones (`vian_jax.learn.export.deploy_spec`: format, sizes, control period, joints, leg
    geometry, PD gains); None: the task has no deployed controller."""
    deploy_controller: str | None = None
    """The class of `vian_jax.sim.deploy` that runs the task's deploy file (its name; written into the file,
    so that the controller, which imports neither JAX nor this registry, knows its class)."""
    c_engine: CEngine | None = None
    """The task's evaluation in the MuJoCo C engine (``python -m vian_jax.evaluate RUN_DIR engine=mujoco``);
    None: the task has none."""
    play: Play | None = None
    """What ``python -m vian_jax.play RUN_DIR`` draws beside the deployed controller (the reference) and
    for how long; None: the task has no player."""
    smoke_note: Callable[[Any], str] = _no_note
    """``cfg -> text``: what the task adds to the note at the end of a preset=smoke run, why its short
    evaluation cannot succeed (empty: nothing to add)."""
