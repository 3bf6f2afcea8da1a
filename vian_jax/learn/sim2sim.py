"""Sim-to-sim: the deployed controller runs the task's evaluation protocol in the MuJoCo C engine.

``python -m vian_jax.evaluate RUN_DIR engine=mujoco`` (docs/deploy.md). Per trial:

* the model is the full-collision A1 (assets/a1_mjcf/scene_full.xml: trunk, hips, thighs and calves
  collide too; MuJoCo's default solver settings), with the box steps where the run has them
  (``env.scene=steps``, the gaits' default), at its own physics step (:data:`PHYSICS_DT`, 2 ms);
* Table I is applied to that ``MjModel``: the run's randomization rows, sampled by the same
  function as in training (:func:`vian_jax.sim.randomize.domain_randomize`), one draw per trial, plus
  the per-episode latency (in whole physics steps) and constant trunk force;
* the robot is driven only through the task's deployed controller (:class:`vian_jax.sim.deploy.Controller`
  for a gait, :class:`vian_jax.tasks.backflip.controller.BackflipController` for a backflip; policy.onnx and
  policy_deploy.json, the deployed artefact): every 20 ms it gets the joint encoders, the IMU's
  orientation and gyro and the lateral position (the odometry of the heading command) from MuJoCo
  sensors, and its joint targets reach the position actuators ``latency`` physics steps later;
* optional perturbations (:class:`Perturbation`): a trunk push (an impulse over 0.1 s through
  ``xfrc_applied``), a slippery patch of floor, a payload on the trunk.

What a trial records and how the trials are judged is the task's (``Task.c_engine``, a
`vian_jax.tasks.base.CEngine`): the gait's 10 m walk with the MJX evaluation's measures
(:func:`vian_jax.tasks.gait.record.c_engine_trial`), the environment's own fall and corridor tests and
MuJoCo's contact list for the feet; the backflip's flip (:func:`vian_jax.tasks.backflip.record.c_engine_trial`)
with the env's pitch, crash and success definitions, plus the non-foot geoms that touch the floor.
Trials run in ``workers`` processes.
"""

from __future__ import annotations

import copy
import dataclasses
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
    """The full-collision model of the run's scene (``env.scene``: its record's ``c_engine_model`` in
    vian_jax.sim.robot.scenes) at ``physics_dt``."""
    from vian_jax.sim.robot import scenes

    model = scenes.get(scene).c_engine_model()
    model.opt.timestep = physics_dt
    return model


def sample_trials(model: mujoco.MjModel, rcfg, num_trials: int, seed: int, physics_dt: float) -> list[TrialSetup]:
    """Table I per trial: the randomized model fields and the episode's latency and force."""
    import jax
    from mujoco import mjx

    from vian_jax.sim import randomize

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
    from vian_jax.sim.robot.model import set_steps, step_geom_ids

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
        from vian_jax.sim.robot import constants as c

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
        from vian_jax.sim.deploy import Reading

        s = data.sensordata
        return Reading(time=float(data.time), q=np.array([s[a][0] for a in self.q]), dq=np.array([s[a][0] for a in self.dq]),
                       quat=s[self.quat].copy(), gyro=s[self.gyro].copy(), y_offset=float(s[self.pos][1] - y0))


class Walk:
    """The deployed controller driving the C-engine model: one control period per :meth:`step`.

    The start is the environment's: the controller's initial targets (gait: the zero action at the
    initial phase; backflip: the standing key frame), feet on the floor, at rest. Joint targets
    reach the actuators ``latency_substeps`` physics steps after they are issued (:func:`vian_jax.sim.envs.base.latency_lags`, as in the MJX env); the episode's constant
    force and the perturbation's push act on the trunk, its slippery patch on the feet.
    """

    def __init__(self, run_dir: str | Path, scene: str, setup: TrialSetup, physics_dt: float = PHYSICS_DT,
                 pert: Perturbation = Perturbation()):
        from vian_jax.sim.deploy import Controller
        from vian_jax.sim.envs import base
        from vian_jax.sim.robot import constants as c
        from vian_jax.sim.robot.model import step_geom_ids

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


def env_config(cfg: TrainConfig):
    """The run's environment configuration (`vian_jax.learn.runs.resolved_env`), its randomization rows
    decided for its scene as the MJX env decides them (terrain_steps null: on with steps)."""
    from vian_jax.learn import runs

    ecfg = runs.resolved_env(cfg)
    return dataclasses.replace(ecfg, randomization=ecfg.randomization.for_scene(ecfg.scene))


def c_engine_protocol(cfg: TrainConfig, where: str | Path = "sim2sim"):
    """The run's task and its C-engine protocol (`vian_jax.tasks.base.CEngine`); ValueError naming
    ``where`` when the task has none or no deployed controller."""
    from vian_jax import tasks

    task = tasks.get(cfg.task)
    if task.c_engine is None or task.deploy_spec is None:
        raise ValueError(f"{where}: task {cfg.task!r} has no C-engine evaluation (its Task.c_engine or deploy_spec is None)")
    return task, task.c_engine


_ENVS: dict = {}


def _env_and_measure(run_dir: str | Path, cfg: TrainConfig, model: mujoco.MjModel):
    """The run's evaluation env (unrandomized) and its task's jitted per-step measure, built once per
    process and run (the first trial's model gives the body ids; every trial's model has the same)."""
    from vian_jax.learn import runs
    from vian_jax.motion.reference import load_reference

    key = (str(run_dir), repr(cfg))
    if key not in _ENVS:
        env = runs.eval_env(cfg, load_reference(Path(run_dir) / "reference.npz"), randomize=False)
        _ENVS[key] = env, c_engine_protocol(cfg, run_dir)[1].measure(env, model)
    return _ENVS[key]


def run_trial(run_dir: str | Path, cfg: TrainConfig, setup: TrialSetup, num_steps: int, physics_dt: float = PHYSICS_DT,
              pert: Perturbation = Perturbation()) -> dict[str, np.ndarray]:
    """One trial of the run's task (its ``CEngine.trial``): the deployed controller walking the
    C-engine model of the env's scene from the env's start; per-step arrays (steps,)."""
    walk = Walk(run_dir, env_config(cfg).scene, setup, physics_dt, pert)
    env, measure = _env_and_measure(run_dir, cfg, walk.model)
    return c_engine_protocol(cfg, run_dir)[1].trial(walk, env, measure, num_steps)


def _trial_job(args) -> dict[str, np.ndarray]:
    return run_trial(*args)


def rollouts(run_dir: str | Path, cfg: TrainConfig, num_trials: int, num_steps: int, physics_dt: float = PHYSICS_DT,
             pert: Perturbation = Perturbation(), workers: int = 2) -> dict[str, np.ndarray]:
    """All trials' per-step arrays stacked as (steps, trials, ...), trials over ``workers`` processes."""
    from vian_jax.learn import runs

    ev, rcfg = runs.resolved_eval(cfg), _randomization(cfg)
    setups = sample_trials(c_engine_model(env_config(cfg).scene, physics_dt), rcfg, num_trials, ev.seed, physics_dt)
    jobs = [(str(run_dir), cfg, s, num_steps, physics_dt, pert) for s in setups]
    if workers > 1 and num_trials > 1:
        from vian_jax import cli

        # each worker silences the libraries' start-up lines (MJX's Warp probe) before its first trial imports them
        with multiprocessing.get_context("spawn").Pool(min(workers, num_trials), initializer=cli.quiet_third_party) as pool:
            trials = pool.map(_trial_job, jobs)
    else:
        trials = [_trial_job(j) for j in jobs]
    return {k: np.stack([tr[k] for tr in trials], axis=-1 if np.ndim(trials[0][k]) == 0 else 1) for k in trials[0]}


def _randomization(cfg: TrainConfig):
    """The evaluation's randomization rows: the run's, all off unless both cfg.randomize and eval.randomize."""
    from vian_jax.learn import runs

    rcfg = env_config(cfg).randomization
    return dataclasses.replace(rcfg, enabled=rcfg.enabled and cfg.randomize and runs.resolved_eval(cfg).randomize)


def evaluate(run_dir: str | Path, *, cfg: TrainConfig, num_trials: int | None = None, out: str | Path | None = None,
             overrides: list[str] | tuple[str, ...] = (), physics_dt: float = PHYSICS_DT, pert: Perturbation = Perturbation(),
             workers: int = 2, duration: float | None = None) -> dict:
    """The run's evaluation protocol in the C engine through its deployed controller (its task's
    `CEngine`: the gait's 10 m walk, the backflip's flip); writes and returns the results.

    ``duration`` [s] replaces the protocol's trial length (default: the MJX evaluation's)."""
    from vian_jax.learn import export, runs

    cfg = runs.prepare(cfg)  # a config.yaml read as it is stored, too
    task, protocol = c_engine_protocol(cfg, run_dir)
    run_dir = Path(run_dir)
    export.ensure_deploy_files(run_dir)  # checked against the run's manifest, or written from the checked policy
    ev = cfg.eval
    n = num_trials or ev.num_trials
    env = runs.eval_env(cfg, runs.load_reference(run_dir), randomize=False)
    dt = float(env.dt)
    steps = protocol.num_steps(env, cfg) if duration is None else int(math.ceil(duration / dt))
    traj = rollouts(run_dir, cfg, n, steps, physics_dt, pert, workers)
    shared = {"num_trials": n, "seed": ev.seed, "duration_s": steps * dt, "randomize": bool(_randomization(cfg).enabled),
              "deterministic": True}
    results = {
        "task": cfg.task, "clip": cfg.clip, "variant": cfg.variant,
        "engine": {"name": "mujoco", "version": mujoco.__version__, "model": "scene_full.xml (full collisions, default solver)",
                   "scene": env_config(cfg).scene, "physics_dt_s": physics_dt,
                   "policy": f"policy.onnx via {task.deploy_controller} (onnxruntime)"},
        "perturbation": {**dataclasses.asdict(pert), "label": pert.label()},
        **protocol.results(traj, env, cfg, shared),
    }
    if overrides:
        results["overrides"] = list(overrides)
    results["files"] = runs.file_hashes(run_dir, (*runs.RUN_FILES, *export.DEPLOY_FILES))
    runs.write_results(results, out or runs.results_path(run_dir, [ENGINE_SUFFIX]))
    return results


def split_engine(overrides: list[str] | tuple[str, ...]) -> tuple[str, list[str]]:
    """("mjx" or "mujoco", the other overrides) from the evaluate CLI's ``key=value`` list (``engine=`` may be given once)."""
    engines = [o.split("=", 1)[1] for o in overrides if o.startswith("engine=")]
    if len(engines) > 1 or (engines and engines[0] not in ("mjx", "mujoco")):
        raise ValueError(f"engine: expected one of engine=mjx (default) or {ENGINE_SUFFIX}, got {engines}")
    return (engines[0] if engines else "mjx"), [o for o in overrides if not o.startswith("engine=")]
