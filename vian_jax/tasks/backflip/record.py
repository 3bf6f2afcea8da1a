"""The backflip task: its evaluation (randomized trials in MJX), the open-loop plan in the C engine, its registration.

Per trial (the env's metrics, vian_jax/tasks/backflip/env.py; docs/backflip.md):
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

The env and its configuration are vian_jax.tasks.backflip.env; the reference is the clip's aperiodic
key-frame reference (vian_jax.motion.reference.build_aperiodic_reference). ``python -m vian_jax.evaluate
RUN_DIR`` evaluates a trained run (writes RUN_DIR/eval.json); ``python -m vian_jax.backflip_eval
--open-loop`` plays the zero-action plan on the full-collision model in the MuJoCo C engine and
prints the rotation it achieves; ``python -m vian_jax.play RUN_DIR`` shows the deployed controller's
flip in the C engine beside a ghost of the reference's trunk (:func:`trunk_ghost`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax.tasks.base import PLAY_SIDE_OFFSET, CEngine, Marker, Play, Task
from vian_jax.tasks.backflip.env import BackflipConfig, BackflipEnv

_FILE = "vian_jax/tasks/backflip/record.py"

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
    from vian_jax.sim.rollout import rollout

    if num_trials < 1 or num_steps < 1:
        raise ValueError(f"{_FILE} rollout_backflip: expected num_trials >= 1 and num_steps >= 1, got {num_trials}, {num_steps}")
    return rollout(env, policy, rng, num_trials, num_steps, randomization_fn, trace=_trace)


def _trace(first, nxt) -> dict:
    """What `rollout_backflip` records per step (one function, so that a precompiled rollout serves it)."""
    return {key: nxt.metrics[key] for key in TRACE_KEYS}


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


def trial_steps(env, duration: float | None = None) -> int:
    """A trial's control periods: ``duration`` [s], by default the nominal plan, ``success.hold_time``
    and 1 s, in whole periods (rounded up)."""
    if duration is None:
        duration = float(env.nominal_duration + env.config.success.hold_time + 1.0)
    return int(math.ceil(duration / env.dt))


def evaluate_backflip(env, policy: Callable, *, num_trials: int = 20, seed: int = 1234, duration: float | None = None,
                      randomization_fn: Callable | None = None) -> dict[str, Any]:
    """Evaluates ``policy`` on the backflip ``env`` (a BackflipEnv) in ``num_trials`` trials.

    Args:
        env: the environment to evaluate in (its randomization rows apply through
            ``randomization_fn`` and its per-episode rows inside ``step``).
        policy: ``policy(obs, key) -> (action, extras)`` (Brax inference function, or
            vian_jax.learn.runs.zero_policy(13) for the open-loop plan).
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
    steps = trial_steps(env, duration)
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

    from vian_jax.tasks.backflip import env as bf
    from vian_jax.sim.robot import constants as c, kinematics, scenes

    if env is None:
        plain = BackflipConfig()
        env = BackflipEnv(config=dataclasses.replace(plain, randomization=dataclasses.replace(plain.randomization, enabled=False)))
    cfg = env.config
    m = scenes.get(cfg.scene).c_engine_model()  # the full-collision model of the env's ground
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
    steps = trial_steps(env, duration)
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
# The deployed controller (vian_jax.tasks.backflip.controller.BackflipController) and the protocol in the C engine
# (vian_jax.learn.sim2sim): the flat full-collision model, trials as long as the MJX evaluation's, and per
# step the env's own definitions (unwrapped pitch, the geometric crash check, the success detector,
# the reference angle) with MuJoCo's foot contacts, plus the C engine's record of non-foot geoms
# touching the floor (shins, thighs, hips, trunk), which the feet-only MJX model cannot have.


def deploy_spec(env, cfg) -> dict[str, Any]:
    """The backflip's fields of policy_deploy.json (vian_jax.learn.export.deploy_spec): the observation layout
    and action mapping of vian_jax/tasks/backflip/env.py and its nominal key-frame plan (poses, segment
    durations, roles, video times)."""
    ecfg, plan = env.config, env.plan
    return {
        "observation_layout": ["joint_pos_history - nominal (newest first)", "gravity_trunk", "gyro_trunk", "feet_fk_trunk",
                               "pitch_unwrapped / 2pi, sin, cos", "one_hot_next_keyframe (K)", "segment_progress",
                               "next_nominal_pose - nominal", "last_action"],
        "action_layout": ["joint offsets of the next key frame (12, x joint_range)", "interval factor (1)"],
        "plan": {"poses": np.asarray(plan.poses).tolist(), "intervals": np.asarray(plan.intervals).tolist(),
                 "video_times": np.asarray(plan.video_times).tolist(), "roles": list(plan.roles),
                 "time_scale": float(ecfg.plan.time_scale)},
        "action": {"joint_range": list(ecfg.action.joint_range), "interval_range": list(ecfg.action.interval_range)},
    }


def reference_pitch(reference, video_times, ecfg, step, seg, s):
    """beta_ref [rad], the clip's body angle after control period ``step`` (1, 2, ...) on the env's
    reference clock (vian_jax/tasks/backflip/env.py ``step``): ``reward.reference_clock`` "time", the
    elapsed time over ``plan.time_scale``; "plan", the key-frame clock (``seg``, ``s``)."""
    from vian_jax.motion.reference import sample
    from vian_jax.tasks.backflip import env as bf

    if ecfg.reward.reference_clock == "plan":
        tau = bf.video_time(seg, s, video_times)
    else:
        tau = bf.elapsed_video_time(step * ecfg.ctrl_dt, ecfg.plan.time_scale, video_times)
    return sample(reference, tau / reference.period)["beta"]


def c_engine_measure(env, model):
    """A jitted function of one control step's C-engine state that applies the env's definitions: the
    unwrapped pitch, roll, the geometric crash check (body clearance), the success detector and the
    reference angle on the env's clock (``model``: the C engine's, for the body ids of the crash check)."""
    from vian_jax.sim import rewards
    from vian_jax.sim.envs import base
    from vian_jax.tasks.backflip import env as bf

    ecfg = env.config
    ids = {k: (np.asarray(v) if not isinstance(v, float) else v) for k, v in bf.BackflipEnv._body_ids(model).items()}
    video_times = jnp.asarray(env.plan.video_times)
    reference = env.reference

    @jax.jit
    def measure(progress, beta_prev, qpos, xpos, xmat, any_foot, step, seg, s):
        quat = qpos[3:7] / jnp.linalg.norm(qpos[3:7])
        beta = bf.unwrap_step(beta_prev, bf.pitch_angle(base.quat_to_mat(quat)))
        roll = base.quat_to_rpy(quat)[0]
        clearance = bf.body_clearance(xpos, xmat, ids)
        crash = clearance < ecfg.termination.crash_margin
        progress, landing = bf.success_update(progress, beta, roll, qpos[2], any_foot, crash, ecfg.ctrl_dt, ecfg.success)
        beta_ref = reference_pitch(reference, video_times, ecfg, step, seg, s)
        return progress, beta, {
            "success": progress.success, "max_rotation": progress.max_rotation, "pitch_rotation": beta,
            "landing": landing.astype(jnp.float32), "landed": progress.landed, "tilt": bf.tilt_from_upright(beta, roll),
            "crash": crash.astype(jnp.float32), "angle_consistency": rewards.angle(beta_ref, beta),
            "angle_error": jnp.abs(beta_ref - beta), "body_clearance": clearance,
        }

    return measure


def c_engine_trial(walk, env, measure, num_steps: int) -> dict[str, np.ndarray]:
    """One backflip trial in the C engine; per-step arrays (steps,) of :data:`TRACE_KEYS`, ``alive`` and
    ``done`` (as :func:`rollout_backflip` records them), plus ``keyframe``, ``body_clearance`` and
    ``body_contact`` (1 while a non-foot geom touches the floor; first names in ``body_contact_geoms``)."""
    from vian_jax.tasks.backflip import env as bf

    ecfg = env.config
    data, ctrl, start = walk.data, walk.ctrl, walk.start
    keys = (*TRACE_KEYS, "alive", "done", "keyframe", "body_clearance", "body_contact")
    out = {k: np.zeros(num_steps) for k in keys}
    progress, beta, alive, first_touch = bf.initial_progress(), jnp.zeros(()), 1.0, []
    for t in range(num_steps):
        out["alive"][t] = alive
        if alive == 0.0:  # the trial ended: keep its last values (trial_metrics reads only up to the end)
            for k in keys:
                if k not in ("alive", "done"):
                    out[k][t] = out[k][t - 1]
            out["done"][t] = 1.0
            continue
        cmd = walk.step()
        bad = not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
        any_foot = float(np.max(walk.foot_contact(ecfg.contact_threshold)))
        qpos = np.where(np.isfinite(data.qpos), data.qpos, 0.0)
        progress, beta, m = measure(progress, beta, qpos, data.xpos.copy(), data.xmat.reshape(-1, 3, 3).copy(),
                                    np.float32(any_foot), np.int32(t + 1), np.int32(cmd.keyframe),
                                    np.float32(cmd.segment_progress))
        for k, v in m.items():
            out[k][t] = float(v)
        touching = walk.body_contacts()
        if touching and not first_touch:
            first_touch = [f"{(t + 1) * ctrl.dt:.2f} s"] + touching
        out["body_contact"][t] = float(bool(touching))
        out["x_position"][t], out["y_position"][t] = data.qpos[0] - start[0], data.qpos[1] - start[1]
        out["trunk_height"][t] = data.qpos[2]
        out["keyframe"][t] = cmd.keyframe
        done = bool(m["crash"] > 0.5 or bad)
        out["done"][t] = float(done)
        alive = 0.0 if done else alive
    out["body_contact_geoms"] = np.array(" ".join(first_touch))
    return out


def c_engine_steps(env, cfg) -> int:
    """A trial's control periods: those of :func:`evaluate_backflip` (``eval.time_limit``, by default the
    nominal plan, hold_time and 1 s)."""
    return trial_steps(env, cfg.eval.time_limit)


def c_engine_results(traj: dict, env, cfg, protocol: dict) -> dict[str, Any]:
    """:func:`evaluate_backflip`'s measures and summary of the C engine's trials, plus per trial the least
    body clearance, the steps with a non-foot geom on the floor and the first such contact."""
    trials = trial_metrics(traj, float(env.dt), float(env.config.success.hold_time))
    for j, trial in enumerate(trials):
        live = slice(0, trial["steps"])
        trial["min_body_clearance"] = float(np.min(traj["body_clearance"][live, j]))
        trial["body_contact_steps"] = int(np.sum(traj["body_contact"][live, j] > 0.5))
        trial["first_body_contact"] = str(traj["body_contact_geoms"][j]) or None
    return {**summarize_backflip(trials), "protocol": protocol, "trials": trials}


# --------------------------------------------------------------------------------------------
# The player (python -m vian_jax.play RUN_DIR): the reference's trunk, a ghost beside the flip.

GHOST_RGBA = (0.55, 0.75, 1.0, 0.5)  #: the ghost trunk box: translucent light blue
NOSE_RGBA = (1.0, 0.5, 0.0, 1.0)  #: the ghost's nose pointer (the robot's: the same, half opaque)
BACK_RGBA = (0.6, 0.2, 0.8, 1.0)  #: the ghost's back pointer (the trunk's +z)
NOSE_LENGTH, BACK_LENGTH = 0.3, 0.2  #: the pointers' length from the trunk's centre [m]
POINTER_RADIUS, TIP_RADIUS = 0.012, 0.025  #: a pointer's rod and its ball at the tip [m]


def pitch_rotation(beta: float) -> np.ndarray:
    """World <- trunk rotation (3, 3) of a trunk pitched by ``beta`` (nose up > 0, upright yaw and roll):
    a turn of -beta about the world y axis, whose pitch_angle (atan2(R[2, 0], R[0, 0])) is beta."""
    c, s = math.cos(beta), math.sin(beta)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def pointer(tail, direction, length: float, rgba) -> list[Marker]:
    """A rod (capsule) from ``tail`` along the unit vector ``direction`` for ``length`` [m], and a ball at its tip."""
    tail, z = np.asarray(tail, np.float64), np.asarray(direction, np.float64)
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    frame = np.stack([x, np.cross(z, x), z], axis=1)  # its third column: the rod's axis
    return [Marker("capsule", (POINTER_RADIUS, length / 2, 0.0), tail + z * length / 2, frame, rgba),
            Marker("sphere", (TIP_RADIUS, 0.0, 0.0), tail + z * length, np.eye(3), rgba)]


def trunk_ghost(trunk_pos, trunk_rot, beta_ref: float, half_size) -> list[Marker]:
    """The reference's trunk beside the robot: a translucent box of the trunk's ``half_size`` centred
    ``PLAY_SIDE_OFFSET`` from the robot's trunk ``trunk_pos``, pitched by ``beta_ref``, with pointers
    along its nose (+x) and its back (+z); then a pointer along the robot's own nose (``trunk_rot``'s
    first column), to compare with the ghost's. In that order: box, nose (rod, ball), back (rod,
    ball), robot's nose (rod, ball)."""
    rot = pitch_rotation(beta_ref)
    centre = np.asarray(trunk_pos, np.float64) + np.asarray(PLAY_SIDE_OFFSET)
    return [
        Marker("box", tuple(np.asarray(half_size, np.float64)), centre, rot, GHOST_RGBA),
        *pointer(centre, rot[:, 0], NOSE_LENGTH, NOSE_RGBA),
        *pointer(centre, rot[:, 2], BACK_LENGTH, BACK_RGBA),
        *pointer(trunk_pos, np.asarray(trunk_rot)[:, 0], NOSE_LENGTH, (*NOSE_RGBA[:3], 0.5)),
    ]


def play_markers(run_dir, env_cfg, walk):
    """The player's markers of a flip: :func:`trunk_ghost` at the reference angle of the env's clock
    (:func:`reference_pitch`; the run's reference.npz, the key frames' video times of its deploy file)."""
    import json
    from pathlib import Path

    import mujoco

    from vian_jax.motion.reference import load_reference
    from vian_jax.sim.deploy import DEPLOY_FILE
    from vian_jax.sim.robot import constants as c

    reference = load_reference(Path(run_dir) / "reference.npz")
    video_times = jnp.asarray(json.loads((Path(run_dir) / DEPLOY_FILE).read_text())["plan"]["video_times"])
    half_size = walk.model.geom_size[mujoco.mj_name2id(walk.model, mujoco.mjtObj.mjOBJ_GEOM, c.TRUNK_GEOM)].copy()

    pitch = jax.jit(lambda step, seg, s: reference_pitch(reference, video_times, env_cfg, step, seg, s))

    def markers(walk, cmd, step: int) -> list[Marker]:
        beta_ref = float(pitch(np.int32(step), np.int32(cmd.keyframe), np.float32(cmd.segment_progress)))
        return trunk_ghost(walk.data.qpos[:3], walk.data.xmat[walk.trunk_id].reshape(3, 3), beta_ref, half_size)

    return markers


def play_seconds(env_cfg, walk) -> float:
    """How long the player plays a flip by default: a C-engine trial, the nominal plan (the deploy
    file's segment durations), ``success.hold_time`` and 1 s, in whole control periods [s]."""
    dt = walk.ctrl.dt
    return math.ceil((float(np.sum(walk.ctrl.intervals)) + env_cfg.success.hold_time + 1.0) / dt) * dt


# --------------------------------------------------------------------------------------------
# The task's registration (vian_jax.tasks.REGISTRY).


def build_reference(cfg, track, keypoints) -> tuple[Any, Any]:
    """The clip's aperiodic (key-frame) reference and its details."""
    from vian_jax.motion import reference as ref_lib

    return ref_lib.build_aperiodic_reference(track, return_details=True)


def protocol(env, policy: Callable, cfg, num_trials: int | None = None) -> dict[str, Any]:
    """:func:`evaluate_backflip` with the run's ``cfg.eval`` (trials, seed, time limit: the shared
    `vian_jax.config.EvalConfig`, the backflip's protocol has no fields of its own; the deterministic
    flag recorded)."""
    ev = cfg.eval
    results = evaluate_backflip(env, policy, num_trials=num_trials or ev.num_trials, seed=ev.seed, duration=ev.time_limit)
    results["protocol"]["deterministic"] = ev.deterministic
    return results


TASK = Task(name="backflip", env_class=BackflipEnv, config_class=BackflipConfig, build_reference=build_reference,
            evaluate=protocol, format_table=format_backflip_table, reference_index="cycle",
            summary="a standing backflip from the clip's key frames (aperiodic reference)",
            deploy_spec=deploy_spec, deploy_controller="vian_jax.tasks.backflip.controller:BackflipController",
            c_engine=CEngine(measure=c_engine_measure, trial=c_engine_trial, num_steps=c_engine_steps,
                             results=c_engine_results),
            play=Play(markers=play_markers, seconds=play_seconds))
