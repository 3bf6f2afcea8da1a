"""The backflip task: its evaluation (randomized trials in MJX), the open-loop plan in the C engine, its registration.

Per trial (the env's metrics, vian_jax/envs/backflip.py; docs/backflip.md):
* success: the env's latched success flag (full backward turn, landing on the feet without any
  body-ground contact, then ``success.hold_time`` upright);
* max_rotation: the largest unwrapped pitch reached [rad] (2 pi = one full backward turn);
* landing_tilt: at the landing step (first foot contact after the flight), the distance from the
  upright pose sqrt((beta - 2 pi)^2 + roll^2) [rad]; NaN when it never landed;
* landing_distance: horizontal distance of the trunk from its start at the landing step [m];
* settled_tilt: the same tilt at the end of the hold window (landing + hold_time) or at the end of
  the trial [rad];
* angle_consistency: mean over the trial's live steps of r_a = exp(-5 (beta_ref - beta)^2), and
  angle_error: mean |beta_ref - beta| [rad] (beta_ref on the env's key-frame clock);
* crashed: the episode ended on a body-ground crash.

The env and its configuration are vian_jax.envs.backflip; the reference is the clip's aperiodic
key-frame reference (vian_jax.reference.build_aperiodic_reference). ``python -m vian_jax.evaluate
RUN_DIR`` evaluates a trained run (writes RUN_DIR/eval.json); ``python -m vian_jax.backflip_eval
--open-loop`` plays the zero-action plan on the full-collision model in the MuJoCo C engine and
prints the rotation it achieves.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax.envs.backflip import BackflipConfig, BackflipEnv
from vian_jax.tasks.base import Task

_FILE = "vian_jax/tasks/backflip.py"

#: Per-step metrics of the env that the evaluation reads.
TRACE_KEYS: tuple[str, ...] = ("success", "max_rotation", "pitch_rotation", "landing", "landed", "tilt", "crash",
                               "angle_consistency", "angle_error", "x_position", "y_position", "trunk_height")


def rollout_backflip(env, policy: Callable, rng: jax.Array, num_trials: int, num_steps: int,
                     randomization_fn: Callable | None = None) -> dict[str, np.ndarray]:
    """Runs ``num_trials`` trials of ``num_steps`` control steps; per-step arrays (steps, trials).

    ``policy(obs, key) -> (action, extras)`` as Brax's inference functions; ``randomization_fn``
    Brax's ``(model, rng) -> (model, in_axes)``, one model per trial. Keys: :data:`TRACE_KEYS`, and
    ``alive`` (1 while the trial's episode has not ended before the step) and ``done``.
    """
    from vian_jax.rollout import rollout

    if num_trials < 1 or num_steps < 1:
        raise ValueError(f"{_FILE} rollout_backflip: expected num_trials >= 1 and num_steps >= 1, got {num_trials}, {num_steps}")
    return rollout(env, policy, rng, num_trials, num_steps, randomization_fn,
                   trace=lambda first, nxt: {key: nxt.metrics[key] for key in TRACE_KEYS})


def trial_metrics(traj: dict[str, np.ndarray], dt: float, hold_time: float) -> list[dict[str, Any]]:
    """Per-trial measures (module docstring) from :func:`rollout_backflip`'s arrays."""
    alive = np.asarray(traj["alive"]) > 0
    steps, trials = alive.shape
    hold_steps = max(int(round(hold_time / dt)), 1)
    out = []
    for j in range(trials):
        live = alive[:, j]
        last = int(np.nonzero(live)[0].max()) if live.any() else 0
        sl = slice(0, last + 1)
        landing = np.nonzero((traj["landing"][sl, j] > 0.5))[0]
        land = int(landing[0]) if landing.size else None
        settle = min(land + hold_steps, last) if land is not None else last
        crashed = bool(np.any(traj["crash"][sl, j] > 0.5))
        success_steps = np.nonzero(traj["success"][sl, j] > 0.5)[0]
        out.append({
            "success": bool(success_steps.size),
            "success_time": float((success_steps[0] + 1) * dt) if success_steps.size else None,
            "max_rotation": float(np.max(traj["max_rotation"][sl, j])),
            "final_rotation": float(traj["pitch_rotation"][last, j]),
            "landed": land is not None,
            "landing_time": float((land + 1) * dt) if land is not None else None,
            "landing_tilt": float(traj["tilt"][land, j]) if land is not None else math.nan,
            "landing_distance": float(np.hypot(traj["x_position"][land, j], traj["y_position"][land, j])) if land is not None else math.nan,
            "settled_tilt": float(traj["tilt"][settle, j]),
            "angle_consistency": float(np.mean(traj["angle_consistency"][sl, j])),
            "angle_error": float(np.mean(traj["angle_error"][sl, j])),
            "crashed": crashed,
            "steps": last + 1,
        })
    return out


def summarize_backflip(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate and means over trials (NaN-aware for the landing measures)."""
    def mean(key):
        vals = np.array([t[key] for t in trials], dtype=np.float64)
        return float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan

    return {
        "success_rate": float(np.mean([t["success"] for t in trials])),
        "crash_rate": float(np.mean([t["crashed"] for t in trials])),
        "landed_rate": float(np.mean([t["landed"] for t in trials])),
        "mean_max_rotation": mean("max_rotation"),
        "mean_landing_tilt": mean("landing_tilt"),
        "mean_landing_distance": mean("landing_distance"),
        "mean_settled_tilt": mean("settled_tilt"),
        "mean_angle_consistency": mean("angle_consistency"),
        "mean_angle_error": mean("angle_error"),
        "num_trials": len(trials),
    }


def evaluate_backflip(env, policy: Callable, *, num_trials: int = 20, seed: int = 1234, duration: float | None = None,
                      randomization_fn: Callable | None = None) -> dict[str, Any]:
    """Evaluates ``policy`` on the backflip ``env`` (a BackflipEnv) in ``num_trials`` trials.

    Args:
        env: the environment to evaluate in (its randomization rows apply through
            ``randomization_fn`` and its per-episode rows inside ``step``).
        policy: ``policy(obs, key) -> (action, extras)`` (Brax inference function, or
            vian_jax.runs.zero_policy(13) for the open-loop plan).
        num_trials: independent trials (one randomized model each).
        seed: PRNG seed of the trials.
        duration: trial length [s]; default: the nominal plan plus hold_time plus 1 s.
        randomization_fn: Brax ``(model, rng) -> (model, in_axes)``; default ``env.randomization_fn``
            (None when the env's randomization is off).

    Returns:
        The summary (:func:`summarize_backflip`: success_rate, mean_max_rotation, mean_landing_tilt,
        mean_landing_distance, mean_settled_tilt, mean_angle_consistency, mean_angle_error, ...),
        the ``protocol`` and ``trials`` (per-trial dicts of :func:`trial_metrics`).
    """
    cfg = env.config
    if duration is None:
        duration = env.nominal_duration + cfg.success.hold_time + 1.0
    steps = int(math.ceil(duration / env.dt))
    rfn = env.randomization_fn if randomization_fn is None else randomization_fn
    traj = rollout_backflip(env, policy, jax.random.PRNGKey(seed), num_trials, steps, rfn)
    trials = trial_metrics(traj, float(env.dt), float(cfg.success.hold_time))
    return {
        **summarize_backflip(trials),
        "protocol": {"num_trials": num_trials, "seed": seed, "duration_s": steps * float(env.dt),
                     "randomize": rfn is not None or bool(cfg.randomization.enabled)},
        "trials": trials,
    }


def format_backflip_table(results: dict[str, Any]) -> str:
    """A two-line table of a result dict of :func:`evaluate_backflip` / :func:`evaluate_run`."""
    head = (f"{'variant':<8} {'success':>8} {'max rot':>8} {'land tilt':>9} {'land dist':>9} {'settled':>8}"
            f" {'r_a':>6} {'|dbeta|':>8} {'crash':>6} {'trials':>7}")
    row = (f"{str(results.get('variant', '-')):<8} {results['success_rate']:>8.2f} {results['mean_max_rotation']:>8.2f}"
           f" {results['mean_landing_tilt']:>9.3f} {results['mean_landing_distance']:>9.3f} {results['mean_settled_tilt']:>8.3f}"
           f" {results['mean_angle_consistency']:>6.3f} {results['mean_angle_error']:>8.3f} {results['crash_rate']:>6.2f}"
           f" {results['num_trials']:>7d}")
    return head + "\n" + row


# --------------------------------------------------------------------------------------------
# The open-loop plan in the MuJoCo C engine (full collision).


def open_loop_check(env=None, *, duration: float | None = None, mass_scale: float = 1.0, latency_s: float = 0.0,
                    friction: float | None = None) -> dict[str, Any]:
    """Plays the zero-action plan of ``env`` (default: the backflip env, randomization off) in the C engine on the
    full-collision model (MuJoCo's default solver) and measures the flip.

    The clock, targets, beta and crash/success rules are the env's own functions, so the numbers
    are those the MJX env would report for action 0 up to the physics engine. ``mass_scale``,
    ``latency_s`` (whole physics steps) and ``friction`` (floor) perturb the robot for a quick
    robustness look. Returns rotation (final and max) [rad], success, crash (and when), landing
    time and tilt, peak trunk height, and the time series (t, beta, z).
    """
    import mujoco

    from vian_jax.envs import backflip as bf
    from vian_jax.robot import constants as c
    from vian_jax.robot import kinematics
    from vian_jax.robot.model import load_model

    if env is None:
        plain = BackflipConfig()
        env = BackflipEnv(config=dataclasses.replace(plain, randomization=dataclasses.replace(plain.randomization, enabled=False)))
    cfg = env.config
    m = load_model("full")
    m.opt.timestep = cfg.sim_dt
    if mass_scale != 1.0:
        m.body_mass[1:] *= mass_scale
    if friction is not None:
        m.geom_friction[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM), 0] = friction
    d = mujoco.MjData(m)
    q0 = np.asarray(env.plan.poses[0], dtype=np.float64)
    h = c.FOOT_RADIUS - float(np.min(np.asarray(kinematics.feet_fk(jnp.asarray(q0, jnp.float32)))[:, 2]))
    d.qpos[:] = np.concatenate([[0.0, 0.0, h, 1.0, 0.0, 0.0, 0.0], q0])
    d.ctrl[:] = q0
    mujoco.mj_forward(m, d)
    ids = bf.BackflipEnv._body_ids(m)
    ids = {k: (np.asarray(v) if not isinstance(v, float) else v) for k, v in ids.items()}

    n_sub = env.n_substeps
    delay = int(round(latency_s / cfg.sim_dt))
    if duration is None:
        duration = env.nominal_duration + cfg.success.hold_time + 1.0
    steps = int(math.ceil(duration / cfg.ctrl_dt))
    seg, s = jnp.ones((), jnp.int32), jnp.zeros(())
    q_from = jnp.asarray(q0, jnp.float32)
    poses = jnp.asarray(env.plan.poses)
    intervals = np.asarray(env.plan.intervals)
    progress = bf.initial_progress()
    beta_cum = jnp.zeros(())
    pending = [q0.copy() for _ in range(delay + 1)]
    series, crash_time, landing_time, landing_tilt, peak = [], None, None, math.nan, 0.0
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    for i in range(steps):
        interval = float(intervals[min(int(seg) - 1, len(intervals) - 1)])
        q_next = poses[min(int(seg), env.num_keys - 1)]
        seg_new, s_new, reached = bf.advance_clock(seg, s, cfg.ctrl_dt, jnp.asarray(interval), env.num_keys)
        if int(seg) < env.num_keys:
            q_des = bf.segment_targets(q_from, q_next, 1.0 if bool(reached) else s_new)
        else:
            q_des = q_next
        if bool(reached):
            q_from = q_next
        seg, s = seg_new, s_new
        target = np.clip(np.asarray(q_des, dtype=np.float64), lo, hi)
        for _ in range(n_sub):
            pending.append(target)
            d.ctrl[:] = pending.pop(0)
            mujoco.mj_step(m, d)
        rot = d.xmat[1].reshape(3, 3)
        beta_cum = bf.unwrap_step(beta_cum, bf.pitch_angle(jnp.asarray(rot)))
        quat = d.qpos[3:7]
        roll = math.atan2(2 * (quat[0] * quat[1] + quat[2] * quat[3]), 1 - 2 * (quat[1] ** 2 + quat[2] ** 2))
        clearance = float(bf.body_clearance(jnp.asarray(d.xpos), jnp.asarray(d.xmat.reshape(-1, 3, 3)), ids))
        feet_z = d.site_xpos[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, sname) for sname in c.FEET_SITES], 2]
        any_foot = float(np.any(feet_z - c.FOOT_RADIUS < cfg.contact_threshold))
        crash = clearance < cfg.termination.crash_margin
        progress, landing = bf.success_update(progress, beta_cum, jnp.asarray(roll), jnp.asarray(d.qpos[2]),
                                              jnp.asarray(any_foot), jnp.asarray(crash), cfg.ctrl_dt, cfg.success)
        t = (i + 1) * cfg.ctrl_dt
        peak = max(peak, float(d.qpos[2]))
        series.append((t, float(beta_cum), float(d.qpos[2])))
        if bool(landing):
            landing_time, landing_tilt = t, float(bf.tilt_from_upright(beta_cum, jnp.asarray(roll)))
        if crash:
            crash_time = t
            break
    return {
        "final_rotation": float(beta_cum),
        "max_rotation": float(progress.max_rotation),
        "success": bool(progress.success > 0),
        "crashed": crash_time is not None,
        "crash_time": crash_time,
        "landing_time": landing_time,
        "landing_tilt": landing_tilt,
        "peak_height": peak,
        "roles": env.plan.roles,
        "series": np.asarray(series),
    }


# --------------------------------------------------------------------------------------------
# The task's registration (vian_jax.tasks.REGISTRY).


def build_reference(cfg, track, keypoints) -> tuple[Any, Any]:
    """The clip's aperiodic (key-frame) reference and its details."""
    from vian_jax import reference as ref_lib

    return ref_lib.build_aperiodic_reference(track, return_details=True)


def protocol(env, policy: Callable, cfg, num_trials: int | None = None) -> dict[str, Any]:
    """:func:`evaluate_backflip` with the run's ``cfg.eval`` (trials, seed; the deterministic flag recorded)."""
    ev = cfg.eval
    results = evaluate_backflip(env, policy, num_trials=num_trials or ev.num_trials, seed=ev.seed)
    results["protocol"]["deterministic"] = ev.deterministic
    return results


TASK = Task(name="backflip", env_class=BackflipEnv, config_class=BackflipConfig, build_reference=build_reference,
            evaluate=protocol, format_table=format_backflip_table,
            summary="a standing backflip from the clip's key frames (aperiodic reference)")
