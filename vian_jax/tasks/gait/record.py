"""The gait task's evaluation protocol: the paper's task, randomized trials of "move forward 10 m".

Per trial (definitions in docs/method.md):
* success: the trunk reaches x >= `distance` from its start within the time limit, without a fall
  (termination) and never more than `corridor` metres from the start line;
* speed: forward distance / elapsed time, where elapsed time ends at success, at termination, or at
  the time limit;
* stamp consistency: over the trial's steps (until it ends) and the four feet, the fraction where
  the robot's foot contact equals the animal's reference contact d_i;
* movement consistency: over steps and feet where the reference foot speed is at least delta, the
  mean cosine between the reference's and the robot's body-frame foot velocity.

The same measures judge the C engine's trials (vian_jax.learn.sim2sim runs this module's ``c_engine_*``
functions through the deployed controller, vian_jax.sim.deploy.Controller, whose file's gait fields are
:func:`deploy_spec`). The env and its configuration are
vian_jax.tasks.gait.env; the reference is the clip's gait cycle (X-11 or raw, by the variant), played by
phase or, with ``reference.index=time``, as the clip's own cycles in time.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax.config import EvalConfig
from vian_jax.tasks.base import PLAY_SIDE_OFFSET, CEngine, Marker, Play, Task
from vian_jax.tasks.gait.env import GaitConfig, GaitEnv


def gait_trace(first, nxt) -> dict:
    """What a gait trial records per step: trunk xy from the start, and the consistency metrics."""
    n = nxt.done.shape[0]
    m = nxt.metrics
    return {
        "xy": nxt.pipeline_state.qpos[:, :2] - first.pipeline_state.qpos[:, :2],
        "stamp": m.get("stamp_consistency", jnp.full((n,), jnp.nan)),
        "motion": m.get("movement_consistency", jnp.full((n,), jnp.nan)),
        "motion_weight": m.get("movement_active", jnp.ones((n,))),
        "out_of_corridor": m.get("out_of_corridor", jnp.zeros((n,))),
    }


#: A trial's outcomes: it succeeded, or why it did not (fell: terminated by a fall; left the corridor:
#: |y| beyond the corridor; out of time: still walking at the time limit, short of the distance).
OUTCOMES = ("success", "fell", "left_corridor", "out_of_time")
#: How the printed line and the figure name each outcome.
OUTCOME_WORDS = {"success": "reached the distance", "fell": "fell", "left_corridor": "left the corridor",
                 "out_of_time": "out of time"}
#: Seconds between two points of a trial's recorded path (eval.json's "path", the paths figure).
PATH_INTERVAL_S = 0.25


def trial_path(xy: np.ndarray, stop: int, dt: float, interval: float = PATH_INTERVAL_S) -> list[list[float]]:
    """The trunk's (x, y) from the start [m] every `interval` seconds up to step `stop` and at `stop`
    itself, rounded to the millimetre: the path a top view draws."""
    every = max(1, int(round(interval / dt)))
    idx = sorted(set(range(0, stop + 1, every)) | {stop})
    return np.round(np.asarray(xy)[idx], 3).tolist()


def trial_metrics(traj: dict, dt: float, distance: float, corridor: float) -> dict:
    """Per-trial success, speed and consistencies from `rollout`'s arrays with :func:`gait_trace` (see module
    docstring), each trial's outcome (:data:`OUTCOMES`) and its path (:func:`trial_path`)."""
    x, y = traj["xy"][..., 0], traj["xy"][..., 1]
    alive = traj["alive"] > 0  # alive when the step was taken
    steps, trials = x.shape
    reached = (x >= distance) & alive
    strayed = (np.abs(y) > corridor) & alive
    ended = traj["done"].astype(bool) & alive
    out = []
    for j in range(trials):
        first = lambda m: int(np.argmax(m[:, j])) if m[:, j].any() else None  # noqa: E731
        t_reach, t_stray, t_end = first(reached), first(strayed), first(ended)
        stop = min(t for t in (t_reach, t_stray, t_end, steps - 1) if t is not None)
        success = t_reach is not None and t_reach == stop and (t_stray is None or t_stray > t_reach)
        elapsed = (stop + 1) * dt
        terminated = t_end is not None and t_end == stop and not success
        left = (t_stray is not None and t_stray <= stop) or (terminated and traj["out_of_corridor"][stop, j] > 0)
        live = alive[: stop + 1, j]
        w = traj["motion_weight"][: stop + 1, j] * live
        motion = traj["motion"][: stop + 1, j]
        trial = {
            "success": bool(success),
            "distance": float(x[stop, j]),
            "time": float(elapsed),
            "speed": float(x[stop, j] / elapsed),
            "fell": bool(terminated and not left),
            "left_corridor": bool(left),
            "path": trial_path(traj["xy"][:, j], stop, dt),
            "stamp_consistency": float(np.nanmean(traj["stamp"][: stop + 1, j][live])),
            "movement_consistency": float(np.nansum(motion * w) / max(np.sum(w), 1e-9)),
        }
        trial["outcome"] = outcome_of(trial)  # from the flags above
        out.append(trial)
    return out


def outcomes_known(traj: dict, distance: float, corridor: float) -> bool:
    """True when every trial of `rollout`'s arrays so far has reached `distance`, left the corridor or
    ended: `trial_metrics` of these arrays is then what it would be for the whole time limit."""
    alive = traj["alive"] > 0
    x, y = traj["xy"][..., 0], traj["xy"][..., 1]
    event = ((x >= distance) | (np.abs(y) > corridor) | traj["done"].astype(bool)) & alive
    return bool(event.any(axis=0).all())


def outcome_of(trial: dict) -> str:
    """A trial's outcome (:data:`OUTCOMES`), also for trials recorded before outcomes were (success, fell, left_corridor)."""
    if "outcome" in trial:
        return trial["outcome"]
    return "success" if trial["success"] else "left_corridor" if trial["left_corridor"] else "fell" if trial["fell"] else "out_of_time"


def summarize(trials: list[dict]) -> dict:
    """Success rate, the means of the per-trial measures and the count of each failure cause."""
    keys = ("success", "speed", "stamp_consistency", "movement_consistency", "distance")
    outcomes = [outcome_of(t) for t in trials]
    return {
        "success_rate": float(np.mean([t["success"] for t in trials])),
        **{f"mean_{k}": float(np.mean([t[k] for t in trials])) for k in keys if k != "success"},
        "num_trials": len(trials),
        "failures": {k: outcomes.count(k) for k in OUTCOMES[1:]},
    }


def failures_line(results: dict) -> str:
    """One line of an eval file's failed trials by cause, with the forward distances where each ended,
    e.g. "failures: fell 2 (at 2.7, 4.4 m), left the corridor 4 (at 2.7-4.9 m), out of time 0"."""
    parts = []
    for cause in OUTCOMES[1:]:
        word = OUTCOME_WORDS[cause]
        at = sorted(t["distance"] for t in results.get("trials", []) if outcome_of(t) == cause)
        where = ""
        if at:
            where = f" (at {', '.join(f'{d:.1f}' for d in at)} m)" if len(at) <= 3 else f" (at {at[0]:.1f}-{at[-1]:.1f} m)"
        parts.append(f"{word} {len(at)}{where}")
    return "failures: " + ", ".join(parts)


@dataclasses.dataclass
class GaitEvalConfig(EvalConfig):
    """The paper's task: move steadily forward 10 m within 40 s, in a corridor along the start line;
    20 trials with domain randomization (the shared fields: `vian_jax.config.EvalConfig`)."""

    time_limit: float = 40.0
    """A trial's length [s]."""
    distance: float = 10.0
    """Forward distance to reach for success [m]."""
    corridor: float = 1.0
    """Allowed lateral deviation from the start line [m]."""

    def check(self, where: str = "eval") -> None:
        """The shared checks, then distance and corridor > 0."""
        super().check(where)
        for name in ("distance", "corridor"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{where}.{name}={getattr(self, name)}: expected a length > 0 [m]")


def evaluate_gait(env, policy, ev, num_trials: int | None = None, randomization_fn=None) -> dict:
    """The protocol of `ev` (a :class:`GaitEvalConfig`: distance, time_limit, corridor, seed, num_trials) run
    with `policy` in `env` (already the evaluation's env: vian_jax.learn.runs.eval_env), one model per
    trial from `randomization_fn` (default: the env's own, None where its randomization is off);
    the summary, the protocol and the per-trial measures."""
    from vian_jax.sim.rollout import rollout

    n = num_trials or ev.num_trials
    steps = int(round(ev.time_limit / env.dt))
    rfn = env.randomization_fn if randomization_fn is None else randomization_fn
    traj = rollout(env, policy, jax.random.PRNGKey(ev.seed), n, steps, rfn, trace=gait_trace,
                   until=functools.partial(outcomes_known, distance=ev.distance, corridor=ev.corridor))
    trials = trial_metrics(traj, float(env.dt), ev.distance, ev.corridor)
    return {
        "protocol": {"distance_m": ev.distance, "time_limit_s": ev.time_limit, "corridor_m": ev.corridor,
                     "randomize": ev.randomize, "deterministic": ev.deterministic, "seed": ev.seed,
                     "scene": env.config.scene, "steps_x_m": steps_span(env.config)},
        **summarize(trials),
        "trials": trials,
    }


def steps_span(env_cfg: GaitConfig) -> list[float] | None:
    """Where the scene's box steps lie along x from the start [m]: from the first step's near edge to
    the far edge of the last at the widest steps the randomization draws; None on a scene without."""
    from vian_jax.sim.robot import constants as c
    from vian_jax.sim.robot.scenes import SCENES

    if not SCENES[env_cfg.scene].terrain_steps:
        return None
    rnd = env_cfg.randomization.for_scene(SCENES[env_cfg.scene])
    widest = max(rnd.step_width_range) if rnd.on("terrain_steps") else c.STEP_DEFAULT_WIDTH
    return [c.STEP_DEFAULT_START_X, round(c.STEP_DEFAULT_START_X + (2 * c.NUM_STEPS - 1) * widest, 3)]


def format_table(results: dict) -> str:
    """The printed table of a gait eval.json: the paper's four measures."""
    from vian_jax.config import clip_stem

    clip = clip_stem(results["clip"])
    width = max(12, len(clip))  # a long clip name widens its column: the table stays aligned
    head = f"{'variant':<9} {'clip':<{width}} {'success':>8} {'speed m/s':>10} {'stamp':>7} {'movement':>9} {'trials':>7}"
    row = (
        f"{results['variant']:<9} {clip:<{width}} {results['success_rate']:>8.2f}"
        f" {results['mean_speed']:>10.3f} {results['mean_stamp_consistency']:>7.3f}"
        f" {results['mean_movement_consistency']:>9.3f} {results['num_trials']:>7d}"
    )
    return head + "\n" + row + ("\n" + failures_line(results) if "trials" in results else "")


def trials_figure(results: dict, out_png: str | Path) -> Path | None:
    """A top view of every trial's path (eval.json's "path"): the corridor's bounds, the distance to
    reach, and a mark where each failed trial ended, coloured by cause; None for results without paths."""
    trials = [t for t in results.get("trials", []) if t.get("path")]
    if not trials:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vian_jax.config import clip_label

    proto = results.get("protocol", {})
    corridor, distance = float(proto.get("corridor_m", 1.0)), float(proto.get("distance_m", 10.0))
    colors = {"success": "tab:green", "fell": "tab:red", "left_corridor": "tab:orange", "out_of_time": "tab:purple"}
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.axhspan(-corridor, corridor, color="0.93", zorder=0)
    for y in (-corridor, corridor):
        ax.axhline(y, color="0.5", lw=0.8, ls="--")
    ax.axvline(distance, color="0.3", lw=0.8)
    if proto.get("steps_x_m"):  # the trunk starts at the origin: the steps' x is their distance from it
        lo, hi = proto["steps_x_m"]
        ax.axvspan(lo, hi, color="tab:brown", alpha=0.12, zorder=0, label="box steps (Table I)")
    seen = set()
    for t in trials:
        cause = outcome_of(t)
        xy = np.asarray(t["path"])
        label = None if cause in seen else f"{OUTCOME_WORDS[cause]} ({sum(outcome_of(u) == cause for u in trials)})"
        seen.add(cause)
        ax.plot(xy[:, 0], xy[:, 1], color=colors[cause], lw=1.0, alpha=0.8, label=label)
        if cause != "success":
            ax.plot(*xy[-1], "x", color=colors[cause], ms=7, mew=2)
    engine = results.get("engine", {}).get("name", "mjx")
    ax.set(xlabel="forward x from the start [m]", ylabel="lateral y [m]", xlim=(-0.5, distance + 0.5),
           ylim=(-1.6 * corridor, 1.6 * corridor),
           title=f"{clip_label(results.get('clip', ''), 48)} ({results.get('variant', '')}), {engine}: {len(trials)} trials,"
                 f" success {results.get('success_rate', float('nan')):.2f}")
    ax.legend(loc="upper left", fontsize=8, ncol=4)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


# --------------------------------------------------------------------------------------------
# The deployed controller (vian_jax.sim.deploy.Controller) and the protocol in the C engine (vian_jax.learn.sim2sim).


def deploy_spec(env, cfg) -> dict:
    """The gait's fields of policy_deploy.json (vian_jax.learn.export.deploy_spec): the observation layout and
    action mapping of vian_jax/tasks/gait/env.py, the reference foot trajectory and the nominal feet."""
    from vian_jax.sim.deploy import GAIT_OBSERVATION_LAYOUT
    from vian_jax.sim.robot import constants as c

    ecfg, ref = env.config, env.reference
    return {
        "observation_layout": list(GAIT_OBSERVATION_LAYOUT),
        "init_phase": float(ecfg.init_phase),
        "action": {"scale_range": list(ecfg.action.scale_range), "offset_max": list(ecfg.action.offset_max),
                   "rate_range": list(ecfg.action.rate_range)},
        "steering": {"gain": float(ecfg.steering.gain), "max_heading": float(ecfg.steering.max_heading)},
        "reference": {"foot": np.asarray(ref.foot).tolist(), "period_s": float(ref.period), "periodic": bool(ref.periodic),
                      "cycles": int(getattr(ref, "cycles", 1))},
        "foot_order": list(c.LEG_NAMES),
        "nominal_feet": np.asarray(env.nominal_feet).tolist(),
    }


def c_engine_measure(env, model):
    """A jitted function of one control step's C-engine state that applies the env's definitions:
    (stamp consistency, movement consistency, its active feet, fell, left the corridor)."""
    import types

    from vian_jax.motion.reference import sample
    from vian_jax.sim import rewards

    ref, ecfg = env.reference, env.config

    @jax.jit
    def measure(qpos, qvel, feet, feet_prev, phase, contact, start):
        trunk = env.trunk_state(types.SimpleNamespace(qpos=qpos, qvel=qvel))
        r = sample(ref, phase)
        foot_vel = ((feet - feet_prev) / ecfg.ctrl_dt)[:, jnp.array([0, 2])]
        move_c, move_n = rewards.movement_consistency(r["foot_vel"], foot_vel, ecfg.reward.motion_delta)
        return (rewards.stamp_consistency(r["contact"], contact), move_c, move_n,
                env.fell(trunk, env.feet_world(trunk, feet)), env.out_of_corridor(trunk, start))

    return measure


def c_engine_trial(walk, env, measure, num_steps: int) -> dict[str, np.ndarray]:
    """One trial in the C engine; per-step arrays (steps,) as :func:`gait_trace` records them, plus ``phase``.
    The robot's foot contact is MuJoCo's contact list (a foot geom touching the floor or a step)."""
    ecfg = env.config
    data, ctrl, start = walk.data, walk.ctrl, walk.start
    feet_prev = ctrl.feet_fk(walk.q0)
    out = {k: np.zeros(num_steps) for k in ("stamp", "motion", "motion_weight", "out_of_corridor", "alive", "done", "phase")}
    out["xy"] = np.zeros((num_steps, 2))
    alive = 1.0
    for t in range(num_steps):
        out["alive"][t] = alive
        if alive == 0.0:  # the trial ended: keep its last values (trial_metrics reads only up to the end)
            for k in ("xy", "stamp", "motion", "motion_weight", "out_of_corridor", "phase"):
                out[k][t] = out[k][t - 1]
            out["done"][t] = 1.0
            continue
        cmd = walk.step()
        bad = not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
        feet = ctrl.feet_fk(data.qpos[7:19])
        contact = walk.foot_contact(ecfg.contact_threshold)
        stamp, move_c, move_n, fell, left = (np.asarray(v) for v in measure(
            data.qpos, data.qvel, feet, feet_prev, np.float32(cmd.phase), contact, start))
        feet_prev = feet
        out["xy"][t] = data.qpos[:2] - start[:2]
        out["stamp"][t] = float(stamp)
        out["motion"][t], out["motion_weight"][t] = float(move_c), float(move_n)
        out["out_of_corridor"][t] = float(left)
        out["phase"][t] = cmd.phase
        done = bool(fell or left or bad)
        out["done"][t] = float(done)
        alive = 0.0 if done else alive
    return out


def c_engine_steps(env, cfg) -> int:
    """A trial's control periods: the evaluation's time limit."""
    return int(round(cfg.eval.time_limit / float(env.dt)))


def c_engine_results(traj: dict, env, cfg, protocol: dict) -> dict:
    """The 10 m protocol's measures of the C engine's trials (:func:`trial_metrics`, :func:`summarize`)."""
    ev = cfg.eval
    trials = trial_metrics(traj, float(env.dt), ev.distance, ev.corridor)
    return {
        "protocol": {"distance_m": ev.distance, "time_limit_s": ev.time_limit, "corridor_m": ev.corridor,
                     "scene": env.config.scene, "steps_x_m": steps_span(env.config), **protocol},
        **summarize(trials),
        "trials": trials,
    }


def smoke_note(cfg) -> str:
    """Why a smoke run's gait evaluation cannot succeed: its trials are too short for the distance."""
    e = cfg.eval
    return (f": a trial of {e.time_limit:g} s cannot cover the task's {e.distance:g} m (that would take"
            f" {e.distance / e.time_limit:g} m/s)")


# --------------------------------------------------------------------------------------------
# The player (python -m vian_jax.play RUN_DIR): the reference feet beside the walk.

#: The feet's colours in FR, FL, RR, RL order (reference beside the robot and commanded on it).
FOOT_COLORS = ((0.9, 0.2, 0.2), (0.2, 0.4, 0.9), (0.1, 0.7, 0.2), (0.9, 0.7, 0.1))


def play_feet(walk, cmd) -> tuple[np.ndarray, np.ndarray]:
    """World positions (4, 3) of the reference feet beside the robot (nominal stance + f_i(phase) at the
    controller's phase, the zero action's foot targets, at the start height under the trunk, shifted
    by ``PLAY_SIDE_OFFSET``) and (4, 3) of the feet the robot is commanded to."""
    from vian_jax.sim.deploy import sample_foot

    ctrl, d = walk.ctrl, walk.data
    ref = sample_foot(ctrl.foot_ref, cmd.phase)
    ref_feet = ctrl.nominal_feet + np.stack([ref[:, 0], np.zeros(4), ref[:, 1]], axis=-1)
    trunk = d.qpos[:3].copy()
    ground = np.array([trunk[0], trunk[1], walk.start[2]])
    rot = d.xmat[walk.trunk_id].reshape(3, 3)
    return ground + np.asarray(PLAY_SIDE_OFFSET) + ref_feet, trunk + cmd.feet @ rot.T


def play_markers(run_dir, env_cfg, walk):
    """The player's markers of a walk: the reference feet (spheres r 2 cm) and the commanded feet (r 1 cm)."""

    def markers(walk, cmd, step: int) -> list[Marker]:
        out = []
        for points, radius, alpha in zip(play_feet(walk, cmd), (0.02, 0.01), (1.0, 0.6)):
            out += [Marker("sphere", (radius, 0.0, 0.0), p, np.eye(3), (*FOOT_COLORS[i], alpha)) for i, p in enumerate(points)]
        return out

    return markers


def play_seconds(env_cfg, walk) -> float:
    """How long the player walks a gait by default: 10 s [s]."""
    return 10.0


# --------------------------------------------------------------------------------------------
# The task's registration (vian_jax.tasks.REGISTRY).


def build_reference(cfg, track, keypoints):
    """The clip's gait cycle and its details: X-11's seasonal pattern (variants vian, x11) or the raw
    series (rl, rl_folded), at the run's `period` if given; the clip's gait-period check applies."""
    from vian_jax import config as config_lib
    from vian_jax.motion import reference as ref_lib

    ref, details = ref_lib.build_reference(track, use_x11=config_lib.uses_x11(cfg), period=cfg.period,
                                           contact=cfg.reference.contact, return_details=True)
    keypoints.check_gait_period(float(ref.period))
    return ref, details


def index_reference(ref, details, cfg):
    """The reference the env plays: the folded cycle, or with ``reference.index=time`` (variant rl's
    default) the clip's own cycles one after another (vian_jax.motion.reference.time_reference)."""
    from vian_jax import config as config_lib
    from vian_jax.motion import reference as ref_lib

    return ref_lib.time_reference(ref, details) if config_lib.reference_index(cfg) == "time" else ref


def protocol(env, policy, cfg, num_trials: int | None = None) -> dict:
    """:func:`evaluate_gait` with the run's ``cfg.eval``."""
    return evaluate_gait(env, policy, cfg.eval, num_trials)


def eval_env_config(env_cfg: GaitConfig, ev) -> GaitConfig:
    """The run's env configuration with the evaluation's corridor: a trial ends where the trunk leaves
    ``ev.corridor`` (`termination.corridor_half_width`)."""
    return dataclasses.replace(env_cfg, termination=dataclasses.replace(env_cfg.termination, corridor_half_width=ev.corridor))


TASK = Task(name="gait", env_class=GaitEnv, config_class=GaitConfig, build_reference=build_reference,
            index_reference=index_reference, evaluate=protocol, eval_class=GaitEvalConfig, eval_env_config=eval_env_config,
            format_table=format_table, trials_figure=trials_figure,
            summary="a periodic gait from the clip's cycle (walk, trot, pace, canter)",
            deploy_spec=deploy_spec, deploy_controller="vian_jax.sim.deploy:Controller",
            c_engine=CEngine(measure=c_engine_measure, trial=c_engine_trial, num_steps=c_engine_steps,
                             results=c_engine_results),
            play=Play(markers=play_markers, seconds=play_seconds),
            smoke_note=smoke_note)
