"""Sim-to-sim: the deployed controller walks the 10 m protocol in the MuJoCo C engine.

``python -m vian_jax.evaluate RUN_DIR engine=mujoco`` (docs/deploy.md). Per trial:

* the model is the full-collision A1 (assets/a1_mjcf/scene_full.xml: trunk, hips, thighs and calves
  collide too; MuJoCo's default solver settings), with the box steps where the run has them
  (``env.scene=steps``, the gaits' default), at its own physics step (:data:`PHYSICS_DT`, 2 ms);
* Table I is applied to that ``MjModel``: the run's randomization rows, sampled by the same
  function as in training (:func:`vian_jax.randomize.domain_randomize`), one draw per trial, plus
  the per-episode latency (in whole physics steps) and constant trunk force;
* the robot is driven only through :class:`vian_jax.deploy.Controller` (policy.onnx and
  policy_deploy.json, the deployed artefact): every 20 ms it gets the joint encoders, the IMU's
  orientation and gyro and the lateral position (the odometry of the heading command) from MuJoCo
  sensors, and its joint targets reach the position actuators ``latency`` physics steps later;
* optional perturbations (:class:`Perturbation`): a trunk push (an impulse over 0.1 s through
  ``xfrc_applied``), a slippery patch of floor, a payload on the trunk.

Outcomes and measures are the MJX evaluation's (:func:`vian_jax.tasks.gait.trial_metrics`), with the
environment's own fall and corridor tests; the robot's foot contact is MuJoCo's contact list (a foot
geom touching the floor or a step). Trials run in ``workers`` processes.

A backflip run (task=backflip) gets the protocol of vian_jax/backflip_eval.py instead
(:func:`evaluate_backflip`): the flat full-collision model, trials as long as the MJX evaluation's
(the nominal plan, the hold time and 1 s), the deployed :class:`vian_jax.deploy.BackflipController`,
and per step the env's own definitions (unwrapped pitch, the geometric crash check, the success
detector, the reference angle) with MuJoCo's foot contacts; its per-trial measures and summary are
backflip_eval's, plus the C engine's record of non-foot geoms touching the floor (shins, thighs,
hips, trunk), which the feet-only MJX model cannot have.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import multiprocessing
from pathlib import Path

import mujoco
import numpy as np

from vian_jax.config import TrainConfig

PHYSICS_DT = 0.002  #: C-engine physics step [s] (10 steps per 50 Hz control period)
ENGINE_SUFFIX = "engine=mujoco"  #: the evaluate CLI's switch, and the results file's name part


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """What a robot meets on the way (all off by default)."""

    push_force: float = 0.0
    """Lateral (+y) force of the trunk push [N], held for ``push_duration`` (impulse = force x duration)."""
    push_time: float = 3.0
    """When the push starts [s]."""
    push_duration: float = 0.1
    """How long the push lasts [s]."""
    slippery_friction: float | None = None
    """Sliding friction of the feet on a patch of floor (None: no patch)."""
    slippery_x: tuple[float, float] = (2.0, 4.0)
    """Extent of the patch along the walk [m from the start]."""
    payload: float = 0.0
    """Mass added to the trunk at its centre of mass [kg]."""
    collision_off: tuple[str, ...] = ()
    """Diagnostic: the robot's geoms whose name contains one of these (e.g. "calf" for the shins) get
    no collisions, to find which contact of the full model makes the C engine differ from MJX's feet-only one."""

    def label(self) -> str:
        """Short text for tables."""
        parts = []
        if self.push_force:
            parts.append(f"push {self.push_force:g} N x {self.push_duration:g} s")
        if self.slippery_friction is not None:
            parts.append(f"slippery mu={self.slippery_friction:g} on x in {list(self.slippery_x)}")
        if self.payload:
            parts.append(f"payload {self.payload:g} kg")
        if self.collision_off:
            parts.append(f"no collisions of {'/'.join(self.collision_off)}")
        return ", ".join(parts) or "none"


@dataclasses.dataclass
class TrialSetup:
    """One trial's randomized model fields and episode values (plain NumPy, picklable)."""

    fields: dict[str, np.ndarray]
    latency_substeps: int
    force: np.ndarray


def c_engine_model(scene: str, physics_dt: float = PHYSICS_DT) -> mujoco.MjModel:
    """The full-collision model ("flat" or "steps" scene of the run) at ``physics_dt``."""
    from vian_jax.robot import constants as c
    from vian_jax.robot.model import load_model, steps_spec

    if scene == "steps":
        model = steps_spec(scene_xml=c.SCENE_FULL_XML).compile()
    elif scene in ("flat", "full"):
        model = load_model("full")
    else:
        raise ValueError(f"env.scene={scene!r}: the C-engine evaluation knows 'flat' and 'steps'")
    model.opt.timestep = physics_dt
    return model


def sample_trials(model: mujoco.MjModel, rcfg, num_trials: int, seed: int, physics_dt: float) -> list[TrialSetup]:
    """Table I per trial: the randomized model fields and the episode's latency and force."""
    import jax
    from mujoco import mjx

    from vian_jax import randomize

    k_model, k_episode = jax.random.split(jax.random.PRNGKey(seed))
    fields: dict[str, np.ndarray] = {}
    names = sorted({f for row, fs in randomize.MODEL_FIELDS.items() if rcfg.on(row) for f in fs})
    if names:
        # MJX lacks some of the full model's collision pairs (cylinder-box); no field drawn here depends on them
        mjx_copy = copy.copy(model)
        mjx_copy.geom_contype[:] = 0
        mjx_copy.geom_conaffinity[:] = 0
        batched, _ = randomize.domain_randomize(mjx.put_model(mjx_copy), jax.random.split(k_model, num_trials), rcfg)
        fields = {n: np.asarray(getattr(batched, n)) for n in names}
    episode = jax.vmap(lambda k: randomize.sample_episode_params(k, rcfg, physics_dt))(jax.random.split(k_episode, num_trials))
    return [
        TrialSetup({n: v[j] for n, v in fields.items()}, int(episode.latency_substeps[j]), np.asarray(episode.force[j]))
        for j in range(num_trials)
    ]


def apply_setup(model: mujoco.MjModel, setup: TrialSetup, pert: Perturbation) -> None:
    """Writes a trial's randomized fields and the payload into ``model`` (in place)."""
    from vian_jax.robot.model import set_steps, step_geom_ids

    for name, value in setup.fields.items():
        if name not in ("geom_pos", "geom_size", "geom_rbound", "geom_aabb"):
            getattr(model, name)[:] = value
    steps = step_geom_ids(model)
    if "geom_size" in setup.fields and steps.size:
        size, pos = setup.fields["geom_size"][steps], setup.fields["geom_pos"][steps]
        set_steps(model, 2 * size[:, 2], 2 * size[:, 0], float(pos[0, 0] - size[0, 0]))
    if pert.payload:
        trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        model.body_mass[trunk] += pert.payload
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if model.geom_bodyid[g] > 0 and any(part in name for part in pert.collision_off):
            model.geom_contype[g] = model.geom_conaffinity[g] = 0


class _Sensors:
    """Addresses of the sensors the controller reads (assets/a1_mjcf/a1_full.xml, a1_body.xml)."""

    def __init__(self, model: mujoco.MjModel):
        from vian_jax.robot import constants as c

        def adr(name: str) -> slice:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
            if sid < 0:
                raise ValueError(f"the C-engine model has no sensor {name!r} (assets/a1_mjcf/a1_full.xml)")
            a = model.sensor_adr[sid]
            return slice(a, a + model.sensor_dim[sid])

        self.q = [adr(j.replace("_joint", "_pos")) for j in c.JOINT_NAMES]
        self.dq = [adr(j.replace("_joint", "_vel")) for j in c.JOINT_NAMES]
        self.quat, self.gyro, self.pos = adr(c.ORIENTATION_SENSOR), adr(c.GYRO_SENSOR), adr("imu_pos")

    def reading(self, data: mujoco.MjData, y0: float):
        from vian_jax.deploy import Reading

        s = data.sensordata
        return Reading(time=float(data.time), q=np.array([s[a][0] for a in self.q]), dq=np.array([s[a][0] for a in self.dq]),
                       quat=s[self.quat].copy(), gyro=s[self.gyro].copy(), y_offset=float(s[self.pos][1] - y0))


class Walk:
    """The deployed controller driving the C-engine model: one control period per :meth:`step`.

    The start is the environment's: the controller's initial targets (gait: the zero action at the
    initial phase; backflip: the standing key frame), feet on the floor, at rest. Joint targets
    reach the actuators ``latency_substeps`` physics steps after they are issued (:func:`vian_jax.envs.base.latency_lags`, as in the MJX env); the episode's constant
    force and the perturbation's push act on the trunk, its slippery patch on the feet.
    """

    def __init__(self, run_dir: str | Path, scene: str, setup: TrialSetup, physics_dt: float = PHYSICS_DT,
                 pert: Perturbation = Perturbation()):
        from vian_jax.deploy import Controller
        from vian_jax.envs import base
        from vian_jax.robot import constants as c
        from vian_jax.robot.model import step_geom_ids

        self.ctrl = ctrl = Controller.load(run_dir)
        self.model = model = c_engine_model(scene, physics_dt)
        apply_setup(model, setup, pert)
        self.data = data = mujoco.MjData(model)
        self.sensors = _Sensors(model)
        self.n_sub = round(ctrl.dt / physics_dt)
        if abs(self.n_sub * physics_dt - ctrl.dt) > 1e-9:
            raise ValueError(f"physics_dt={physics_dt}: expected a whole fraction of the control period {ctrl.dt}")
        self.setup, self.pert = setup, pert
        self.trunk_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)
        self.foot_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in c.FEET_GEOMS]
        self.terrain = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM), *step_geom_ids(model).tolist()}
        self.foot_friction = model.geom_friction[self.foot_ids, 0].copy()
        q0 = ctrl.initial_targets()
        height = c.FOOT_RADIUS - np.min(ctrl.feet_fk(q0)[:, 2])
        data.qpos[:] = np.concatenate([[0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0], q0])
        data.ctrl[:] = q0
        mujoco.mj_forward(model, data)
        self.start = data.qpos[:3].copy()
        self.q0 = q0
        self.buffer = np.tile(q0, (1 + math.ceil(setup.latency_substeps / self.n_sub), 1))
        self.lags = np.asarray(base.latency_lags(setup.latency_substeps, self.n_sub))

    def step(self):
        """Sensors -> controller -> ``n_sub`` physics steps; returns the controller's Command."""
        m, d, pert = self.model, self.data, self.pert
        cmd = self.ctrl.step(self.sensors.reading(d, self.start[1]))
        self.buffer = np.concatenate([cmd.q[None], self.buffer[:-1]])
        for k in range(self.n_sub):
            push = pert.push_force if pert.push_time <= d.time < pert.push_time + pert.push_duration else 0.0
            d.xfrc_applied[self.trunk_id, :3] = self.setup.force + np.array([0.0, push, 0.0])
            if pert.slippery_friction is not None:
                on_patch = pert.slippery_x[0] <= d.qpos[0] - self.start[0] < pert.slippery_x[1]
                m.geom_friction[self.foot_ids, 0] = pert.slippery_friction if on_patch else self.foot_friction
            d.ctrl[:] = self.buffer[self.lags[k]]
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)  # sensors of the state at the end of the period
        return cmd

    def body_contacts(self) -> list[str]:
        """Names of the robot's non-foot geoms touching the floor or a step now (shins, thighs, hips, trunk)."""
        names = set()
        for i in range(self.data.ncon):
            con = self.data.contact[i]
            g1, g2 = int(con.geom[0]), int(con.geom[1])
            for g, other in ((g1, g2), (g2, g1)):
                if other in self.terrain and g not in self.terrain and g not in self.foot_ids and con.dist < 0:
                    names.add(mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}")
        return sorted(names)

    def foot_contact(self, threshold: float) -> np.ndarray:
        """(4,) 1 where a foot geom touches the floor or a step (contact distance below ``threshold``)."""
        contact = np.zeros(4)
        for i in range(self.data.ncon):
            con = self.data.contact[i]
            pair = {int(con.geom[0]), int(con.geom[1])}
            if con.dist < threshold and pair & self.terrain:
                for f, g in enumerate(self.foot_ids):
                    contact[f] = max(contact[f], float(g in pair))
        return contact


def run_trial(run_dir: str | Path, cfg: TrainConfig, setup: TrialSetup, num_steps: int, physics_dt: float = PHYSICS_DT,
              pert: Perturbation = Perturbation()) -> dict[str, np.ndarray]:
    """One trial; per-step arrays (steps,) as :func:`vian_jax.tasks.gait.gait_trace` records them, plus ``phase``."""
    env, measure = _measures(run_dir, cfg)
    ecfg = env.config
    walk = Walk(run_dir, ecfg.scene, setup, physics_dt, pert)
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


def env_config(cfg: TrainConfig):
    """The run's gait environment configuration (its stored ``env`` applied to the defaults), its
    randomization rows decided for its scene as the MJX env decides them (terrain_steps null: on with steps)."""
    from vian_jax import envs
    from vian_jax.envs import base

    ecfg = base.apply_overrides(envs.default_config(cfg.task), dict(cfg.env), "env")
    return dataclasses.replace(ecfg, randomization=ecfg.randomization.for_scene(ecfg.scene))


_MEASURES: dict = {}


def _measures(run_dir: str | Path, cfg: TrainConfig):
    """The run's gait env (unrandomized) and a jitted function of one control step's state that applies
    its definitions: (stamp consistency, movement consistency, its active feet, fell, left the corridor).
    Built once per process and run."""
    import types

    import jax
    import jax.numpy as jnp

    from vian_jax import rewards
    from vian_jax.reference import load_reference, sample

    key = (str(run_dir), repr(cfg))
    if key in _MEASURES:
        return _MEASURES[key]
    ref = load_reference(Path(run_dir) / "reference.npz")
    env = _metric_env(cfg, ref)
    ecfg = env.config

    @jax.jit
    def measure(qpos, qvel, feet, feet_prev, phase, contact, start):
        trunk = env.trunk_state(types.SimpleNamespace(qpos=qpos, qvel=qvel))
        r = sample(ref, phase)
        foot_vel = ((feet - feet_prev) / ecfg.ctrl_dt)[:, jnp.array([0, 2])]
        move_c, move_n = rewards.movement_consistency(r["foot_vel"], foot_vel, ecfg.reward.motion_delta)
        return (rewards.stamp_consistency(r["contact"], contact), move_c, move_n,
                env.fell(trunk, env.feet_world(trunk, feet)), env.out_of_corridor(trunk, start))

    _MEASURES[key] = env, measure
    return _MEASURES[key]


def _metric_env(cfg: TrainConfig, reference):
    """The run's gait env (unrandomized), for its trunk-state, fall and corridor definitions."""
    from vian_jax import runs

    return runs.eval_env(cfg, reference, randomize=False)


def _trial_job(args) -> dict[str, np.ndarray]:
    if args[1].task == "backflip":
        return run_backflip_trial(*args)
    return run_trial(*args)


# --------------------------------------------------------------------------------------------
# The backflip (vian_jax/backflip_eval.py's protocol in the C engine).

_FLIP_MEASURES: dict = {}


def _flip_measures(run_dir: str | Path, cfg: TrainConfig, model: mujoco.MjModel):
    """The run's backflip env (unrandomized) and a jitted function of one control step's state that
    applies its definitions: the unwrapped pitch, roll, the geometric crash check (body clearance),
    the success detector and the reference angle on the env's clock. Built once per process and run."""
    import jax
    import jax.numpy as jnp

    from vian_jax import rewards, runs
    from vian_jax.envs import backflip as bf
    from vian_jax.envs import base
    from vian_jax.reference import load_reference, sample

    key = (str(run_dir), repr(cfg))
    if key in _FLIP_MEASURES:
        return _FLIP_MEASURES[key]
    ref = load_reference(Path(run_dir) / "reference.npz")
    env = runs.make_env(cfg, ref, randomize=False)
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
        if ecfg.reward.reference_clock == "plan":
            tau = bf.video_time(seg, s, video_times)
        else:
            tau = bf.elapsed_video_time(step * ecfg.ctrl_dt, ecfg.plan.time_scale, video_times)
        beta_ref = sample(reference, tau / reference.period)["beta"]
        return progress, beta, {
            "success": progress.success, "max_rotation": progress.max_rotation, "pitch_rotation": beta,
            "landing": landing.astype(jnp.float32), "landed": progress.landed, "tilt": bf.tilt_from_upright(beta, roll),
            "crash": crash.astype(jnp.float32), "angle_consistency": rewards.angle(beta_ref, beta),
            "angle_error": jnp.abs(beta_ref - beta), "body_clearance": clearance,
        }

    _FLIP_MEASURES[key] = env, measure
    return _FLIP_MEASURES[key]


def flip_duration(env) -> float:
    """Trial length of the backflip protocol [s]: the nominal plan, hold_time and 1 s (backflip_eval.evaluate_backflip)."""
    return float(env.nominal_duration + env.config.success.hold_time + 1.0)


def run_backflip_trial(run_dir: str | Path, cfg: TrainConfig, setup: TrialSetup, num_steps: int,
                       physics_dt: float = PHYSICS_DT, pert: Perturbation = Perturbation()) -> dict[str, np.ndarray]:
    """One backflip trial; per-step arrays (steps,) of :data:`vian_jax.backflip_eval.TRACE_KEYS`, ``alive``
    and ``done`` (as :func:`vian_jax.backflip_eval.rollout_backflip` records them), plus ``keyframe``,
    ``body_clearance`` and ``body_contact`` (1 while a non-foot geom touches the floor; first names in
    ``body_contact_geoms``)."""
    import jax.numpy as jnp

    from vian_jax.envs import backflip as bf

    walk = Walk(run_dir, "flat", setup, physics_dt, pert)
    env, measure = _flip_measures(run_dir, cfg, walk.model)
    ecfg = env.config
    data, ctrl, start = walk.data, walk.ctrl, walk.start
    keys = ("success", "max_rotation", "pitch_rotation", "landing", "landed", "tilt", "crash", "angle_consistency",
            "angle_error", "x_position", "y_position", "trunk_height", "alive", "done", "keyframe", "body_clearance",
            "body_contact")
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


def evaluate_backflip(run_dir: str | Path, *, cfg: TrainConfig, num_trials: int | None = None, out: str | Path | None = None,
                      overrides: list[str] | tuple[str, ...] = (), physics_dt: float = PHYSICS_DT,
                      pert: Perturbation = Perturbation(), workers: int = 2, duration: float | None = None) -> dict:
    """The backflip protocol of vian_jax/backflip_eval.py in the C engine through the deployed controller:
    the same trial length, per-trial measures and summary; writes and returns the results."""
    from vian_jax import runs
    from vian_jax.tasks import backflip as backflip_eval  # (the shim vian_jax.backflip_eval imports evaluate)
    from vian_jax.reference import load_reference

    run_dir = Path(run_dir)
    ev = cfg.eval
    n = num_trials or ev.num_trials
    env = runs.make_env(cfg, load_reference(run_dir / "reference.npz"), randomize=False)
    dt = float(env.dt)
    duration = flip_duration(env) if duration is None else duration
    steps = int(math.ceil(duration / dt))
    traj = rollouts(run_dir, cfg, n, steps, physics_dt, pert, workers)
    trials = backflip_eval.trial_metrics(traj, dt, float(env.config.success.hold_time))
    for j, trial in enumerate(trials):
        live = slice(0, trial["steps"])
        trial["min_body_clearance"] = float(np.min(traj["body_clearance"][live, j]))
        trial["body_contact_steps"] = int(np.sum(traj["body_contact"][live, j] > 0.5))
        trial["first_body_contact"] = str(traj["body_contact_geoms"][j]) or None
    results = {
        "task": cfg.task, "clip": cfg.clip, "variant": cfg.variant,
        "engine": {"name": "mujoco", "version": mujoco.__version__, "model": "scene_full.xml (full collisions, default solver)",
                   "scene": "flat", "physics_dt_s": physics_dt,
                   "policy": "policy.onnx via vian_jax.deploy.BackflipController (onnxruntime)"},
        "perturbation": {**dataclasses.asdict(pert), "label": pert.label()},
        **backflip_eval.summarize_backflip(trials),
        "protocol": {"num_trials": n, "seed": ev.seed, "duration_s": steps * dt, "randomize": bool(_randomization(cfg).enabled),
                     "deterministic": True},
        "trials": trials,
    }
    if overrides:
        results["overrides"] = list(overrides)
    Path(out or runs.results_path(run_dir, [ENGINE_SUFFIX])).write_text(json.dumps(results, indent=2))
    return results


def rollouts(run_dir: str | Path, cfg: TrainConfig, num_trials: int, num_steps: int, physics_dt: float = PHYSICS_DT,
             pert: Perturbation = Perturbation(), workers: int = 2) -> dict[str, np.ndarray]:
    """All trials' per-step arrays stacked as (steps, trials, ...), trials over ``workers`` processes."""
    ev, rcfg = cfg.eval, _randomization(cfg)
    scene = "flat" if cfg.task == "backflip" else env_config(cfg).scene
    setups = sample_trials(c_engine_model(scene, physics_dt), rcfg, num_trials, ev.seed, physics_dt)
    jobs = [(str(run_dir), cfg, s, num_steps, physics_dt, pert) for s in setups]
    if workers > 1 and num_trials > 1:
        with multiprocessing.get_context("spawn").Pool(min(workers, num_trials)) as pool:
            trials = pool.map(_trial_job, jobs)
    else:
        trials = [_trial_job(j) for j in jobs]
    return {k: np.stack([tr[k] for tr in trials], axis=-1 if np.ndim(trials[0][k]) == 0 else 1) for k in trials[0]}


def _randomization(cfg: TrainConfig):
    """The evaluation's randomization rows: the run's, all off unless both cfg.randomize and eval.randomize."""
    rcfg = env_config(cfg).randomization
    return dataclasses.replace(rcfg, enabled=rcfg.enabled and cfg.randomize and cfg.eval.randomize)


def evaluate(run_dir: str | Path, *, cfg: TrainConfig, num_trials: int | None = None, out: str | Path | None = None,
             overrides: list[str] | tuple[str, ...] = (), physics_dt: float = PHYSICS_DT, pert: Perturbation = Perturbation(),
             workers: int = 2) -> dict:
    """The 10 m protocol in the C engine through the deployed controller; writes and returns the results."""
    from vian_jax import export, runs
    from vian_jax.tasks import gait

    if cfg.task not in ("gait", "backflip"):
        raise ValueError(f"{run_dir}: task {cfg.task!r}: the C-engine evaluation covers the gait and backflip tasks")
    run_dir = Path(run_dir)
    if not (run_dir / export.DEPLOY_FILE).exists() or not (run_dir / export.ONNX_FILE).exists():
        print(f"[vian_jax] {run_dir}: writing the controller's file set (policy.onnx, {export.DEPLOY_FILE})", flush=True)
        export.export_run(run_dir)
    if cfg.task == "backflip":
        return evaluate_backflip(run_dir, cfg=cfg, num_trials=num_trials, out=out, overrides=overrides,
                                 physics_dt=physics_dt, pert=pert, workers=workers)
    ev = cfg.eval
    n = num_trials or ev.num_trials
    dt = float(env_config(cfg).ctrl_dt)
    steps = int(round(ev.time_limit / dt))
    traj = rollouts(run_dir, cfg, n, steps, physics_dt, pert, workers)
    trials = gait.trial_metrics(traj, dt, ev.distance, ev.corridor)
    results = {
        "task": cfg.task, "clip": cfg.clip, "variant": cfg.variant,
        "engine": {"name": "mujoco", "version": mujoco.__version__, "model": "scene_full.xml (full collisions, default solver)",
                   "scene": env_config(cfg).scene, "physics_dt_s": physics_dt,
                   "policy": "policy.onnx via vian_jax.deploy.Controller (onnxruntime)"},
        "perturbation": {**dataclasses.asdict(pert), "label": pert.label()},
        "protocol": {"distance_m": ev.distance, "time_limit_s": ev.time_limit, "corridor_m": ev.corridor,
                     "randomize": ev.randomize, "deterministic": True, "seed": ev.seed},
        **gait.summarize(trials),
        "trials": trials,
    }
    if overrides:
        results["overrides"] = list(overrides)
    Path(out or runs.results_path(run_dir, [ENGINE_SUFFIX])).write_text(json.dumps(results, indent=2))
    return results



def split_engine(overrides: list[str] | tuple[str, ...]) -> tuple[str, list[str]]:
    """("mjx" or "mujoco", the other overrides) from the evaluate CLI's ``key=value`` list (``engine=`` may be given once)."""
    engines = [o.split("=", 1)[1] for o in overrides if o.startswith("engine=")]
    if len(engines) > 1 or (engines and engines[0] not in ("mjx", "mujoco")):
        raise ValueError(f"engine: expected one of engine=mjx (default) or {ENGINE_SUFFIX}, got {engines}")
    return (engines[0] if engines else "mjx"), [o for o in overrides if not o.startswith("engine=")]
