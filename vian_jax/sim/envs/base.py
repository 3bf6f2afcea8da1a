"""Shared MJX code of the A1 tasks: their configuration's shared fields, physics stepping, joint
targets, trunk state, observations, latency, contacts, non-finite states and the reward dispatch
(docs/env.md). When an episode ends is each task's own (the gait's falls and corridor, the backflip's crash).

:class:`A1Env` is a ``brax.envs.base.Env`` that keeps a plain ``mjx.Data`` as
``State.pipeline_state`` and calls ``mjx.step`` directly. It does not go through Brax's
``PipelineEnv``/``brax.mjx.pipeline``: that pipeline converts every physics step's data into Brax
transforms, velocities and contacts, work nobody here reads. The model lives in ``self.sys`` (an
``mjx.Model``) so that a domain-randomization wrapper (``vian_jax.sim.envs.wrappers.RandomizedVmap``,
or Brax's ``DomainRandomizationVmapWrapper``) can swap in the randomized models. Tasks (vian_jax/tasks/gait/env.py, vian_jax/tasks/backflip/env.py) subclass it and share its step's
parts: the standing start, the measurements after the physics, the consistency measures, the
reward total, and the clean observation and metrics.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any

import brax.envs.base as brax_base
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from vian_jax.sim import randomize, rewards
from vian_jax.sim.robot import constants as c, kinematics, scenes

_FILE = "vian_jax/sim/envs/base.py"


# --------------------------------------------------------------------------------------------
# Configuration pieces shared by the tasks.


@dataclasses.dataclass
class NoiseConfig:
    """Uniform observation noise U(-level, level) on what the robot senses (policy input only)."""

    enabled: bool = False
    """Add noise to the policy's observation (the critic's copy stays clean)."""
    joint_pos: float = 0.01
    """Joint position noise [rad] (foot positions follow from the noisy joints)."""
    gyro: float = 0.1
    """Angular velocity noise [rad/s]."""
    gravity: float = 0.03
    """Noise on the gravity direction in the trunk frame [-]."""


@dataclasses.dataclass
class RewardConfig:
    """The reward fields every task has: its weighted terms and the motion term's threshold."""

    scales: dict[str, float] = dataclasses.field(default_factory=dict)
    """Weight per term; each key needs a method _reward_<key> of the task's env."""
    motion_delta: float = 0.1
    """Reference foot speed below which the motion term gives 0 (paper's delta) [m/s]."""


@dataclasses.dataclass
class A1EnvConfig:
    """The fields every task's environment configuration shares (what :class:`A1Env` reads).

    A task's config (vian_jax/tasks/gait/env.py ``GaitConfig``, vian_jax/tasks/backflip/env.py
    ``BackflipConfig``) subclasses it, adds its own fields and sets its own defaults; its
    ``reward`` is a subclass of :class:`RewardConfig`. One object per run; it embeds in
    Hydra/OmegaConf structured configs, and config.yaml records every field.
    """

    scene: str = "flat"
    """The ground: a scene of vian_jax.sim.robot.scenes.SCENES, 'flat' (feet-only contacts) or 'steps' (Table I's box steps)."""
    ctrl_dt: float = c.CTRL_DT
    """Control period [s] (50 Hz)."""
    sim_dt: float = c.SIM_DT
    """Physics step [s]; ctrl_dt must be a whole multiple of it."""
    history: int = 3
    """Number of most recent joint-position readings in the observation [-]."""
    contact_mode: str = "height"
    """Robot foot contact p_i: 'height' (foot sphere above the floor/steps, end of step) or 'distance' (MJX contacts)."""
    contact_threshold: float = 0.0
    """A foot touches when its clearance (or contact distance) is below this [m]; 0 = touching."""
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    """Reward weights and parameters."""
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    """Observation noise."""
    randomization: randomize.RandomizationConfig = dataclasses.field(
        default_factory=lambda: randomize.RandomizationConfig(terrain_steps=None))
    """Domain randomization rows (paper Table I; terrain_steps null: on exactly when the scene has steps)."""

    #: How errors name this configuration ("vian_jax/sim/envs/<task>.py <Task>Config").
    where: typing.ClassVar[str] = f"{_FILE} A1EnvConfig"

    def __post_init__(self) -> None:
        check_config_types(self, self.where)
        if self.contact_threshold < 0:
            raise ValueError(f"{self.where}.contact_threshold: expected >= 0 [m], got {self.contact_threshold!r}")


def check_config_types(cfg: Any, where: str) -> None:
    """Raises if a field of the dataclass ``cfg`` (recursively) does not have its declared type."""
    hints = typing.get_type_hints(type(cfg))
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        hint = hints[f.name]
        origin = typing.get_origin(hint) or hint
        name = f"{where}.{f.name}"
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, hint):
                raise TypeError(f"{name}: expected a {hint.__name__}, got {type(value).__name__}")
            check_config_types(value, f"{where}.{f.name}")
            continue
        if origin is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        elif origin is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif origin is bool:
            ok = isinstance(value, bool)
        elif origin is str:
            ok = isinstance(value, str)
        elif origin in (tuple, list):
            ok = isinstance(value, (tuple, list))
            args = typing.get_args(hint)
            if ok and args and args[-1] is not Ellipsis and len(args) != len(value):
                raise TypeError(f"{name}: expected {len(args)} values, got {len(value)}: {value!r}")
        elif origin is dict:
            ok = isinstance(value, Mapping) and all(
                isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) for k, v in value.items()
            )
        else:
            ok = True
        if not ok:
            raise TypeError(f"{name}: expected {hint}, got {value!r}")


def apply_overrides(cfg: Any, overrides: Mapping[str, Any], where: str) -> Any:
    """A copy of the dataclass ``cfg`` with ``overrides`` applied; nested dataclasses take dicts.

    Unknown keys are an error naming ``where`` (e.g. "vian_jax/tasks/gait/env.py GaitConfig").
    A dict field (reward scales) is updated key by key, so ``env.reward.scales.rotation=0.5`` on the
    command line adds one term; a weight of 0 switches a term off.
    """
    names = {f.name: f for f in dataclasses.fields(cfg)}
    changes = {}
    for key, value in overrides.items():
        if key not in names:
            raise KeyError(f"{where}: unknown field {key!r}; expected one of {sorted(names)}")
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            value = apply_overrides(current, value, f"{where}.{key}")
        elif isinstance(value, (list,)) and isinstance(current, tuple):
            value = tuple(value)
        elif isinstance(value, Mapping) and isinstance(current, dict):
            value = {**current, **value}
        changes[key] = value
    return dataclasses.replace(cfg, **changes)


# --------------------------------------------------------------------------------------------
# Pure helpers.


def quat_to_mat(q: jax.Array) -> jax.Array:
    """Rotation matrix (3, 3), world <- body, of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_to_rpy(q: jax.Array) -> jax.Array:
    """Roll, pitch, yaw [rad] (intrinsic z-y-x) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw])


def push_history(hist: jax.Array, x: jax.Array) -> jax.Array:
    """Newest-first history (H, ...): drops the oldest row and puts ``x`` in front."""
    return jnp.concatenate([x[None], hist[:-1]], axis=0)


def latency_lags(delay_substeps: jax.Array, n_substeps: int) -> jax.Array:
    """For each physics substep k of a control step, how many control steps old its target is.

    A delay of ``delay_substeps`` physics steps means substep k applies the target issued at
    global substep ``n * t + k - delay``, i.e. at control step ``t - ceil((delay - k) / n)``.
    Returns (n_substeps,) int32 >= 0 (an index into a newest-first target buffer).
    """
    k = jnp.arange(n_substeps)
    return jnp.maximum(-jnp.floor_divide(k - delay_substeps, n_substeps), 0).astype(jnp.int32)


def unit_interval_map(a: jax.Array, bounds: tuple[float, float], neutral: float) -> jax.Array:
    """Maps a in [-1, 1] to [lo, hi] piecewise linearly with a = 0 -> ``neutral`` exactly."""
    lo, hi = float(bounds[0]), float(bounds[1])
    a = jnp.clip(a, -1.0, 1.0)
    return jnp.where(a >= 0, neutral + a * (hi - neutral), neutral + a * (neutral - lo))


def check_config(cfg: Any, where: str) -> None:
    """ValueError naming the field of an environment config (`where`: its file or its override
    prefix) whose value no environment can be built with: the physics and control steps, the
    history, the contact mode, an unregistered scene, terrain steps on a scene without them."""
    for name in ("sim_dt", "ctrl_dt"):
        if not getattr(cfg, name) > 0:
            raise ValueError(f"{where}.{name}: expected a time step > 0 [s], got {getattr(cfg, name)}")
    n = cfg.ctrl_dt / cfg.sim_dt
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise ValueError(f"{where}.ctrl_dt: expected a whole multiple of sim_dt={cfg.sim_dt}, got {cfg.ctrl_dt}")
    if cfg.history < 1:
        raise ValueError(f"{where}.history: expected >= 1, got {cfg.history}")
    if cfg.contact_mode not in ("distance", "height"):
        raise ValueError(f"{where}.contact_mode: expected 'distance' or 'height', got {cfg.contact_mode!r}")
    scene = scenes.get(cfg.scene, f"{where}.scene")
    if cfg.randomization.for_scene(scene).on("terrain_steps") and not scene.terrain_steps:
        stepped = " or ".join(f"scene={name!r}" for name in scenes.with_terrain_steps())
        raise ValueError(
            f"{where}.randomization.terrain_steps: needs {stepped} (box steps to randomize), got scene={cfg.scene!r};"
            " for flat ground set terrain_steps to null (it follows the scene) or false"
        )


# --------------------------------------------------------------------------------------------
# The environment base.


class A1Env(brax_base.Env):
    """The A1 in MJX: physics, measurements and bookkeeping shared by the tasks.

    Subclasses set ``config`` (their task's :class:`A1EnvConfig`) before calling
    ``super().__init__``, and implement ``reset``, ``step``, ``action_size`` and one
    ``_reward_<key>`` method per reward scale.
    """

    config: A1EnvConfig
    config_where: str = _FILE
    #: MuJoCo sensors are computed in MJX only when True. The envs read the trunk and joints from
    #: qpos/qvel (what the IMU and encoders measure), so they are off: that skips, among others,
    #: the accelerometer's extra RNE pass in every physics step. Dynamics are unchanged.
    mjx_sensors: bool = False

    def __init__(self, mj_model: mujoco.MjModel | None = None):
        cfg = self.config
        check_config(cfg, self.config_where)
        scene = scenes.get(cfg.scene)
        # terrain_steps null follows the scene (RandomizationConfig.for_scene): the env keeps the decided rows
        cfg = self.config = dataclasses.replace(cfg, randomization=cfg.randomization.for_scene(scene))
        self.n_substeps = int(round(cfg.ctrl_dt / cfg.sim_dt))
        self._check_reward_methods()

        if mj_model is None:
            mj_model = scene.training_model()
        else:
            mj_model = copy.copy(mj_model)
        mj_model.opt.timestep = cfg.sim_dt
        if not self.mjx_sensors:
            mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self.mj_model = mj_model
        self.sys = mjx.put_model(mj_model)
        self.nominal_sys = self.sys

        name2id = lambda kind, name: mujoco.mj_name2id(mj_model, kind, name)  # noqa: E731
        self.trunk_id = name2id(mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)
        joint_qpos = [mj_model.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, j)] for j in c.JOINT_NAMES]
        if self.trunk_id < 0 or list(joint_qpos) != list(range(7, 19)):
            raise ValueError(f"{_FILE}: the scene must have body {c.ROOT_BODY!r} on a free joint and the 12 joints at qpos[7:19]")
        act_joints = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in mj_model.actuator_trnid[:, 0]]
        if tuple(act_joints) != c.JOINT_NAMES:
            raise ValueError(f"{_FILE}: actuators must drive {c.JOINT_NAMES} in order, got {act_joints}")
        self.foot_geom_ids = np.array([name2id(mujoco.mjtObj.mjOBJ_GEOM, g) for g in c.FEET_GEOMS])
        self.step_geom_ids = randomize.step_geom_ids(mj_model)
        self.terrain_geom_ids = np.array([name2id(mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM), *self.step_geom_ids])
        self.ctrl_lo = jnp.asarray(mj_model.actuator_ctrlrange[:, 0], jnp.float32)
        self.ctrl_hi = jnp.asarray(mj_model.actuator_ctrlrange[:, 1], jnp.float32)
        self.nominal_feet = kinematics.feet_fk(jnp.asarray(c.NOMINAL_JOINTS, jnp.float32))
        self.max_delay = randomize.max_latency_substeps(cfg.randomization, cfg.sim_dt)
        #: newest-first buffer of joint targets long enough for the largest latency
        self.ctrl_buffer_len = 1 + math.ceil(self.max_delay / self.n_substeps)

    # ---- Brax interface ------------------------------------------------------------------

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return float(self.config.ctrl_dt)

    @property
    def unwrapped(self) -> "A1Env":
        return self

    @property
    def randomization_config(self) -> randomize.RandomizationConfig:
        """The task's domain-randomization rows (what :func:`randomize.make_randomization_fn` reads)."""
        return self.config.randomization

    @property
    def randomization_fn(self):
        """Brax ``randomization_fn(model, rng)`` for this env's rows, or None when randomization is off.
        The same function object on every call while the rows stay the same object (a compiled rollout
        that closes over it is found again: vian_jax.sim.rollout.precompile)."""
        rows = self.config.randomization
        if not rows.enabled:
            return None
        made = self.__dict__.get("_randomization_fn")
        if made is None or made[0] is not rows:
            made = (rows, randomize.make_randomization_fn(rows))
            self.__dict__["_randomization_fn"] = made
        return made[1]

    # ---- rewards -------------------------------------------------------------------------

    def _check_reward_methods(self) -> None:
        scales = self.config.reward.scales
        missing = [k for k in scales if not callable(getattr(self, f"_reward_{k}", None))]
        if missing:
            have = sorted(n[len("_reward_"):] for n in dir(self) if n.startswith("_reward_"))
            raise ValueError(
                f"{self.config_where}.reward.scales: no method _reward_<key> for {missing}; terms available: {have}"
            )

    def _rewards(self, quantities: Mapping[str, Any]) -> dict[str, jax.Array]:
        """Weighted reward terms: scale * _reward_<key>(quantities), one per scale."""
        return {k: s * getattr(self, f"_reward_{k}")(quantities) for k, s in self.config.reward.scales.items()}

    # ---- episodes ------------------------------------------------------------------------

    def restart_if_new_episode(self, state: brax_base.State) -> dict[str, Any]:
        """The state's info, put back to the episode's start where a new episode begins.

        Brax's ``AutoResetWrapper`` restores a cached first ``pipeline_state`` and ``obs`` when an
        episode ends (fall or time limit) but keeps ``info``. An episode has restarted when the
        physics time is 0 while ``info["episode_step"] > 0``; then the resettable entries
        (``info["initial"]``: phase, histories, target buffer, last action; arrays or pytrees) go back to their start
        values, the per-episode randomization (latency, external force) is drawn anew from the
        rng in ``info``, and the step counter restarts.
        """
        info = state.info
        restart = (state.pipeline_state.time == 0) & (info["episode_step"] > 0)
        rng, k_episode = jax.random.split(info["rng"])
        fresh = randomize.sample_episode_params(k_episode, self.config.randomization, self.config.sim_dt)
        pick = lambda new, old: jnp.where(restart, new, old)  # noqa: E731
        initial = info["initial"]
        return {
            **info,
            **{k: jax.tree_util.tree_map(pick, initial[k], info[k]) for k in initial},
            "episode": jax.tree_util.tree_map(pick, fresh, info["episode"]),
            "episode_step": jnp.where(restart, 0, info["episode_step"]),
            "rng": rng,
        }

    # ---- physics -------------------------------------------------------------------------

    def init_data(self, qpos: jax.Array, ctrl: jax.Array) -> mjx.Data:
        """Physics data at rest at ``qpos`` holding ``ctrl``, with the kinematics computed.

        Only ``mjx.kinematics`` (body, geom and site poses) runs, plus collision detection when
        ``contact_mode`` is "distance": the first ``mjx.step`` recomputes everything else from
        qpos, qvel and ctrl, so a full ``mjx.forward`` here would change no trajectory and costs
        about 15 s more compile time on CPU.
        """
        data = mjx.make_data(self.sys)
        data = data.replace(qpos=qpos, qvel=jnp.zeros(self.sys.nv), ctrl=ctrl)
        data = mjx.kinematics(self.sys, data)
        if self.config.contact_mode == "distance":
            data = mjx.collision(self.sys, data)
        return data

    def joint_targets(self, feet: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Joint targets (12,) for foot-centre targets (4, 3) in the trunk frame, and per-foot IK clip flags."""
        q, clipped = kinematics.feet_ik(feet)
        return jnp.clip(q, self.ctrl_lo, self.ctrl_hi), clipped

    def physics_step(self, data: mjx.Data, ctrl_buffer: jax.Array, delay: jax.Array, force: jax.Array) -> mjx.Data:
        """One control step: ``n_substeps`` MJX steps holding the (delayed) joint targets.

        ``ctrl_buffer`` (L, 12) holds the targets of the last L control steps, newest first;
        substep k applies ``ctrl_buffer[latency_lags(delay)[k]]``. ``force`` (3,) acts on the trunk
        (world frame) throughout.
        """
        data = data.replace(xfrc_applied=data.xfrc_applied.at[self.trunk_id, :3].set(force))
        if self.ctrl_buffer_len == 1:
            schedule = jnp.broadcast_to(ctrl_buffer[0], (self.n_substeps, ctrl_buffer.shape[-1]))
        else:
            schedule = ctrl_buffer[latency_lags(delay, self.n_substeps)]

        def substep(d, ctrl):
            return mjx.step(self.sys, d.replace(ctrl=ctrl)), None

        return jax.lax.scan(substep, data, schedule)[0]

    # ---- measurements --------------------------------------------------------------------

    def trunk_state(self, data: mjx.Data) -> dict[str, jax.Array]:
        """Trunk pose and velocities from qpos/qvel (exact at the end of the step).

        ``gravity``: unit gravity direction in the trunk frame; ``gyro``: angular velocity in the
        trunk frame (MuJoCo's free-joint qvel[3:6], what the IMU's gyro reads); ``lin_vel_body``
        and ``lin_vel`` (world); ``ang_vel`` (world); ``rpy``; ``pos``; ``rot`` (world <- trunk).
        """
        quat = data.qpos[3:7] / jnp.linalg.norm(data.qpos[3:7])
        rot = quat_to_mat(quat)
        lin_vel = data.qvel[0:3]
        gyro = data.qvel[3:6]
        return {
            "pos": data.qpos[0:3],
            "rot": rot,
            "rpy": quat_to_rpy(quat),
            "gravity": -rot[2, :],
            "gyro": gyro,
            "lin_vel": lin_vel,
            "lin_vel_body": rot.T @ lin_vel,
            "ang_vel": rot @ gyro,
        }

    def terrain_clearance(self, points: jax.Array) -> jax.Array:
        """Gap between foot spheres centred at ``points`` (..., 3) and the terrain [m]; < 0: penetrating.

        The terrain is the floor (z = 0) and the axis-aligned box steps, whose position and size
        are read from ``self.sys`` (randomized steps count); a box's signed distance covers its
        top, edges and sides.
        """
        gap = points[..., 2] - c.FOOT_RADIUS
        if self.step_geom_ids.size == 0:
            return gap
        ids = jnp.asarray(self.step_geom_ids)
        pos, size = self.sys.geom_pos[ids], self.sys.geom_size[ids]
        q = jnp.abs(points[..., None, :] - pos) - size
        outside = jnp.sqrt(jnp.sum(jnp.square(jnp.maximum(q, 0.0)), axis=-1))
        sdf = outside + jnp.minimum(jnp.max(q, axis=-1), 0.0)
        return jnp.minimum(gap, jnp.min(sdf, axis=-1) - c.FOOT_RADIUS)

    def foot_contact(self, data: mjx.Data, feet_world: jax.Array) -> jax.Array:
        """Per-foot contact p_i (4,) in {0, 1}.

        ``height`` (default): the foot sphere's gap to the terrain (floor, box steps; see
        :meth:`terrain_clearance`) is below ``contact_threshold``, from the state at the end of the step.
        ``distance``: one of the foot's contacts with a terrain geom in MJX's contact list has
        distance below ``contact_threshold``; that list is computed at the start of the last
        physics substep, one substep stale (docs/env.md has the measurement).
        """
        thr = self.config.contact_threshold
        if self.config.contact_mode == "height":
            return (self.terrain_clearance(feet_world) < thr).astype(jnp.float32)
        con = data._impl.contact
        g1, g2 = con.geom[:, 0], con.geom[:, 1]
        feet = jnp.asarray(self.foot_geom_ids)[:, None]
        terrain = jnp.asarray(self.terrain_geom_ids)[:, None]
        g1_terrain = jnp.any(g1[None] == terrain, axis=0)
        g2_terrain = jnp.any(g2[None] == terrain, axis=0)
        pair = ((g1[None] == feet) & g2_terrain[None]) | ((g2[None] == feet) & g1_terrain[None])
        touching = pair & (con.dist[None] < thr)
        return jnp.any(touching, axis=-1).astype(jnp.float32)

    def feet_world(self, trunk: Mapping[str, jax.Array], feet_trunk: jax.Array) -> jax.Array:
        """Foot centres (4, 3) in the world frame from trunk-frame FK positions."""
        return trunk["pos"] + feet_trunk @ trunk["rot"].T

    @staticmethod
    def nonfinite(data: mjx.Data) -> jax.Array:
        """True when the physics state went non-finite (NaN or inf in qpos, qvel or qacc)."""
        return ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)) & jnp.all(jnp.isfinite(data.qacc)))

    def sanitize(self, data: mjx.Data, bad: jax.Array, qpos_init: jax.Array) -> mjx.Data:
        """Where ``bad``, puts the state back to ``qpos_init`` at rest and time 0 (so the next step
        starts a new episode, :meth:`restart_if_new_episode`): no NaN is carried on."""
        return data.replace(
            time=jnp.where(bad, 0.0, data.time),
            qpos=jnp.where(bad, qpos_init, data.qpos),
            qvel=jnp.where(bad, 0.0, data.qvel),
            qacc=jnp.where(bad, 0.0, data.qacc),
            qacc_warmstart=jnp.where(bad, 0.0, data.qacc_warmstart),
            act=jnp.where(bad, 0.0, data.act),
        )

    def sense(self, q: jax.Array, trunk: Mapping[str, jax.Array], rng: jax.Array | None) -> dict[str, jax.Array]:
        """What the robot senses: joints, gravity direction, gyro and FK foot positions, noisy if configured."""
        noise = self.config.noise
        gravity, gyro = trunk["gravity"], trunk["gyro"]
        if noise.enabled and rng is not None:
            k1, k2, k3 = jax.random.split(rng, 3)
            q = q + noise.joint_pos * jax.random.uniform(k1, q.shape, minval=-1.0, maxval=1.0)
            gyro = gyro + noise.gyro * jax.random.uniform(k2, (3,), minval=-1.0, maxval=1.0)
            gravity = gravity + noise.gravity * jax.random.uniform(k3, (3,), minval=-1.0, maxval=1.0)
        return {"q": q, "gravity": gravity, "gyro": gyro, "feet": kinematics.feet_fk(q)}

    # ---- the parts of a control step every task shares -------------------------------------

    @staticmethod
    def standing_start(q0: jax.Array) -> tuple[jax.Array, jax.Array]:
        """(qpos, feet): the trunk level at the origin and just high enough that the lowest foot
        touches the floor, joints at ``q0``; and the feet (4, 3) in the trunk frame."""
        feet = kinematics.feet_fk(q0)
        height = c.FOOT_RADIUS - jnp.min(feet[:, 2])
        qpos = jnp.concatenate([jnp.array([0.0, 0.0]), height[None], jnp.array([1.0, 0.0, 0.0, 0.0]), q0])
        return qpos, feet

    def measure(self, data: mjx.Data, feet_prev: jax.Array, q_hist: jax.Array, rng: jax.Array) -> dict[str, Any]:
        """What a control step measures after its physics: joints ``q``, the ``trunk`` state, ``feet``
        (trunk frame) and ``feet_world``, foot ``contact``, the feet's (x, z) velocity ``foot_vel``
        (from ``feet_prev``, over one control step), what the robot ``sensed`` (noisy with ``rng``)
        and the joint history ``q_hist`` with the sensed joints pushed in."""
        q = data.qpos[7:19]
        trunk = self.trunk_state(data)
        feet = kinematics.feet_fk(q)
        feet_w = self.feet_world(trunk, feet)
        sensed = self.sense(q, trunk, rng)
        return {
            "q": q, "trunk": trunk, "feet": feet, "feet_world": feet_w, "contact": self.foot_contact(data, feet_w),
            "foot_vel": ((feet - feet_prev) / self.config.ctrl_dt)[:, jnp.array([0, 2])],
            "sensed": sensed, "q_hist": push_history(q_hist, sensed["q"]),
        }

    def consistency(self, ref: Mapping[str, jax.Array], contact: jax.Array, foot_vel: jax.Array) -> dict[str, jax.Array]:
        """The paper's two consistency measures of one step against the reference sample ``ref``:
        ``stamp_consistency``, and ``movement_consistency`` over its ``movement_active`` feet."""
        move_c, move_n = rewards.movement_consistency(ref["foot_vel"], foot_vel, self.config.reward.motion_delta)
        return {"stamp_consistency": rewards.stamp_consistency(ref["contact"], contact),
                "movement_consistency": move_c, "movement_active": move_n}

    @staticmethod
    def total_reward(terms: Mapping[str, jax.Array], bad: jax.Array) -> jax.Array:
        """The sum of the weighted terms, 0 on a step with non-finite physics or a non-finite sum."""
        reward = sum(terms.values()) if terms else jnp.zeros(())
        return jnp.where(bad | ~jnp.isfinite(reward), 0.0, reward)

    @staticmethod
    def clean_obs(obs: Any, bad: jax.Array) -> Any:
        """The observation with every entry 0 on a step with non-finite physics, and non-finite entries 0."""
        return jax.tree_util.tree_map(lambda x: jnp.where(bad | ~jnp.isfinite(x), 0.0, x), obs)

    @staticmethod
    def finite_metrics(metrics: Mapping[str, jax.Array]) -> dict[str, jax.Array]:
        """The metrics with non-finite values as 0."""
        return {k: jnp.where(jnp.isfinite(v), v, 0.0) for k, v in metrics.items()}

