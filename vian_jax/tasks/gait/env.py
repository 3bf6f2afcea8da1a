"""Gait imitation task (paper: periodic motions): the A1 follows a reference foot trajectory.

Action (21 values in [-1, 1]; docs/env.md): per foot a scale A_i = (A_x, A_z), an offset
b_i = (b_x, b_y, b_z), and one phase-rate change Delta T. The foot target in the trunk frame is

    g_i = nominal_i + (A_x f_x(phase) + b_x,  b_y,  A_z f_z(phase) + b_z)

(paper: g_i(t) = A_i(t) f_i(phase) + b_i(t) around the nominal stance), turned into joint targets
by inverse kinematics and tracked by the model's position actuators (kp 100 N m/rad, joint damping
as kd, torque limit 33.5 N m). The phase advances by ctrl_dt / period * (1 + Delta T) per step.
The zero action gives A = 1, b = 0, Delta T = 0: the reference played as it is.

The phase is the position on the reference's grid, wrapping at 1: one folded gait cycle
(``reference.index=cycle``) or, for a time-indexed reference (``Reference.cycles`` = K, see
vian_jax.motion.reference.time_reference), the clip's K cycles, so that the phase is the clip time over
K periods and Delta T changes the clip's playing speed. The policy observes the gait phase
(vian_jax.motion.reference.gait_phase) in both cases.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax.motion.reference import gait_phase, Reference, sample, sine_reference
from vian_jax.sim import randomize, rewards
from vian_jax.sim.envs import base
from vian_jax.sim.envs.base import A1EnvConfig, RewardConfig
from vian_jax.sim.robot import constants as c

_WHERE = "vian_jax/tasks/gait/env.py GaitConfig"

#: Action layout: A (4 feet x (x, z)), then b (4 feet x (x, y, z)), then Delta T.
ACTION_SCALE = slice(0, 8)
ACTION_OFFSET = slice(8, 20)
ACTION_RATE = 20
ACTION_SIZE = 21


@dataclasses.dataclass
class GaitActionConfig:
    """Bounds of the gait action's parts; a = 0 maps to A = 1, b = 0, Delta T = 0 exactly."""

    scale_range: tuple[float, float] = (0.5, 1.5)
    """Range of the per-foot scales A_x, A_z [-] (must contain 1)."""
    offset_max: tuple[float, float, float] = (0.05, 0.05, 0.05)
    """Largest |b| per axis (x, y, z) of the per-foot offsets [m]."""
    rate_range: tuple[float, float] = (-0.3, 0.3)
    """Range of Delta T, the relative change of the phase rate [-] (must contain 0; > -1)."""


@dataclasses.dataclass
class GaitRewardConfig(RewardConfig):
    """Reward weights and parameters (paper: 2 r_lin + 2 r_ang + r_body + r_f + r_g)."""

    scales: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"lin_velocity": 2.0, "yaw_rate": 2.0, "body_posture": 1.0, "stamp": 1.0, "motion": 1.0}
    )
    """Weight per term; each key needs a method GaitEnv._reward_<key> (also: 'termination')."""
    target_velocity: float = 0.3
    """Forward speed at which r_lin saturates [m/s]."""


@dataclasses.dataclass
class GaitTerminationConfig:
    """When an episode ends early."""

    min_trunk_height: float = 0.12
    """Fall: trunk origin less than this above the lowest foot centre [m] (nominal 0.25)."""
    max_roll: float = 0.8
    """Fall: |roll| above this [rad]."""
    max_pitch: float = 0.8
    """Fall: |pitch| above this [rad]."""
    corridor_half_width: float = 1.0
    """Leaving the corridor along +x: |y - y_start| above this [m]."""


@dataclasses.dataclass
class SteeringConfig:
    """Corridor following: a heading command that turns the robot back towards the corridor's line.

    psi_cmd = clip(-gain * (y - y_start), -max_heading, max_heading). The policy observes its heading
    relative to psi_cmd (sin, cos) and r_body's yaw term is taken on that error, so holding the
    command steers back to the line. gain = 0 commands +x (the heading from the start) throughout.
    On the robot, y comes from odometry or the operator, as for any heading command.
    """

    gain: float = 0.5
    """Heading command per metre of lateral offset [rad/m]; 0 switches steering off (docs/env.md: 0.25-1.0 measured)."""
    max_heading: float = 0.3
    """Largest |psi_cmd| [rad]."""


@dataclasses.dataclass
class GaitConfig(A1EnvConfig):
    """Configuration of the gait task: the shared fields (`A1EnvConfig`) on Table I's box steps, and the gait's own."""

    scene: str = "steps"
    """The ground: a scene of vian_jax.sim.robot.scenes.SCENES, 'steps' (Table I's box steps) or 'flat'."""
    init_phase: float = 0.0
    """Reference phase at the start of every episode [-] (the start pose follows it); a fraction of the
    whole grid, i.e. of the K cycles of a time-indexed reference."""
    action: GaitActionConfig = dataclasses.field(default_factory=GaitActionConfig)
    """Action bounds."""
    reward: GaitRewardConfig = dataclasses.field(default_factory=GaitRewardConfig)
    """Reward weights and parameters."""
    termination: GaitTerminationConfig = dataclasses.field(default_factory=GaitTerminationConfig)
    """Fall and corridor limits."""
    steering: SteeringConfig = dataclasses.field(default_factory=SteeringConfig)
    """Heading command that follows the corridor."""

    where: ClassVar[str] = _WHERE

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.steering.gain < 0 or not 0 < self.steering.max_heading < np.pi / 2:
            raise ValueError(
                f"{_WHERE}.steering: expected gain >= 0 [rad/m] and 0 < max_heading < pi/2 [rad], "
                f"got gain={self.steering.gain!r}, max_heading={self.steering.max_heading!r}"
            )
        lo, hi = self.action.scale_range
        if not lo <= 1.0 <= hi or lo < 0:
            raise ValueError(f"{_WHERE}.action.scale_range: expected 0 <= low <= 1 <= high, got {self.action.scale_range!r}")
        if any(b < 0 for b in self.action.offset_max):
            raise ValueError(f"{_WHERE}.action.offset_max: expected values >= 0 [m], got {self.action.offset_max!r}")
        lo, hi = self.action.rate_range
        if not -1.0 < lo <= 0.0 <= hi:
            raise ValueError(f"{_WHERE}.action.rate_range: expected -1 < low <= 0 <= high, got {self.action.rate_range!r}")


# --------------------------------------------------------------------------------------------
# Pure parts of the action.


def map_action(action: jax.Array, cfg: GaitActionConfig) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Splits and scales an action (21,) in [-1, 1] into A (4, 2), b (4, 3) and Delta T ().

    Piecewise linear per part, with a = 0 -> A = 1, b = 0, Delta T = 0 exactly and a = -1 / +1
    at the ends of the configured ranges.
    """
    action = jnp.asarray(action)
    scale = base.unit_interval_map(action[..., ACTION_SCALE], cfg.scale_range, 1.0)
    scale = scale.reshape(*action.shape[:-1], 4, 2)
    offset = jnp.clip(action[..., ACTION_OFFSET], -1.0, 1.0).reshape(*action.shape[:-1], 4, 3)
    offset = offset * jnp.asarray(cfg.offset_max, offset.dtype)
    rate = base.unit_interval_map(action[..., ACTION_RATE], cfg.rate_range, 0.0)
    return scale, offset, rate


def corridor_heading(y_offset: jax.Array, gain: float, max_heading: float) -> jax.Array:
    """Heading command psi_cmd = clip(-gain * y_offset, -max_heading, max_heading) [rad] (SteeringConfig)."""
    return jnp.clip(-gain * jnp.asarray(y_offset), -max_heading, max_heading)


def heading_error(yaw: jax.Array, command: jax.Array) -> jax.Array:
    """yaw - command wrapped to [-pi, pi) [rad]."""
    return jnp.mod(jnp.asarray(yaw) - command + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def foot_targets(nominal: jax.Array, foot_ref: jax.Array, scale: jax.Array, offset: jax.Array) -> jax.Array:
    """g_i = nominal_i + (A_x f_x + b_x, b_y, A_z f_z + b_z): (4, 3) trunk-frame foot targets [m].

    nominal (4, 3), foot_ref (4, 2) = (forward, height) of the reference, scale (4, 2), offset (4, 3).
    """
    fx = scale[..., 0] * foot_ref[..., 0]
    fz = scale[..., 1] * foot_ref[..., 1]
    shaped = jnp.stack([fx, jnp.zeros_like(fx), fz], axis=-1)
    return nominal + shaped + offset


def _check_reference(ref: Reference) -> None:
    where = "vian_jax/tasks/gait/env.py GaitEnv(reference=...)"
    if not isinstance(ref, Reference):
        raise TypeError(f"{where}: expected a vian_jax.motion.reference.Reference, got {type(ref).__name__}")
    if not ref.periodic:
        raise ValueError(f"{where}: the gait task needs a periodic reference (reference.periodic is False)")
    n = ref.foot.shape[0]
    shapes = {"foot": (n, 4, 2), "contact": (n, 4), "foot_vel": (n, 4, 2), "beta": (n,)}
    for name, shape in shapes.items():
        got = tuple(np.shape(getattr(ref, name)))
        if got != shape:
            raise ValueError(f"{where}: reference.{name} must have shape {shape}, got {got}")
    if not float(ref.period) > 0:
        raise ValueError(f"{where}: reference.period must be > 0 s, got {float(ref.period)}")
    for name in ("foot", "contact", "foot_vel"):
        if not np.all(np.isfinite(np.asarray(getattr(ref, name)))):
            raise ValueError(f"{where}: reference.{name} has non-finite values")


# --------------------------------------------------------------------------------------------
# The environment.


class GaitEnv(base.A1Env):
    """Gait imitation on MJX (Brax env). Observation: dict with 'state' and 'privileged_state'."""

    config_where = _WHERE

    def __init__(self, config: GaitConfig | None = None, reference: Reference | None = None, mj_model=None):
        self.config = GaitConfig() if config is None else config
        if not isinstance(self.config, GaitConfig):
            raise TypeError(f"{_WHERE}: expected a GaitConfig, got {type(self.config).__name__}")
        self.reference = sine_reference() if reference is None else reference
        _check_reference(self.reference)
        self.reference = jax.tree_util.tree_map(lambda x: jnp.asarray(x), self.reference)
        super().__init__(mj_model)
        h = self.config.history
        self.state_size = 12 * h + 3 + 2 + 3 + 12 + 2 + ACTION_SIZE
        self.privileged_size = self.state_size + 12 + 3 + 3 + 3 + 1 + 4 + len(randomize.PRIVILEGED_NAMES)

    # ---- sizes ---------------------------------------------------------------------------

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

    @property
    def observation_size(self) -> dict[str, tuple[int]]:
        return {"state": (self.state_size,), "privileged_state": (self.privileged_size,)}

    # ---- pieces --------------------------------------------------------------------------

    def _phase_targets(self, phase: jax.Array, action: jax.Array):
        scale, offset, rate = map_action(action, self.config.action)
        ref = sample(self.reference, phase)
        return foot_targets(self.nominal_feet, ref["foot"], scale, offset), ref, rate

    def heading(self, trunk: dict[str, jax.Array], start: jax.Array) -> jax.Array:
        """The trunk's yaw relative to the corridor-following heading command [rad] (SteeringConfig)."""
        st = self.config.steering
        return heading_error(trunk["rpy"][2], corridor_heading(trunk["pos"][1] - start[1], st.gain, st.max_heading))

    def _obs(self, sensed, q_hist, phase, action, trunk, heading, clean, contact, feet_world, priv_params):
        # the gait phase (paper: sin, cos), also for a time-indexed reference of K cycles
        two_pi_phase = 2.0 * jnp.pi * gait_phase(self.reference, phase)
        state = jnp.concatenate([
            (q_hist - jnp.asarray(c.NOMINAL_JOINTS, jnp.float32)).reshape(-1),
            sensed["gravity"],
            # IMU heading (yaw from the start, as the A1's IMU reports it) relative to the heading
            # command: without it the policy cannot hold the +x corridor (measured: half the
            # episodes left it).
            jnp.stack([jnp.sin(heading), jnp.cos(heading)]),
            sensed["gyro"],
            sensed["feet"].reshape(-1),
            jnp.stack([jnp.sin(two_pi_phase), jnp.cos(two_pi_phase)]),
            action,
        ])
        height = trunk["pos"][2] - jnp.min(feet_world[:, 2])
        privileged = jnp.concatenate([
            state,
            clean - jnp.asarray(c.NOMINAL_JOINTS, jnp.float32),
            trunk["gyro"],
            trunk["gravity"],
            trunk["lin_vel_body"],
            height[None],
            contact,
            priv_params,
        ])
        return {"state": state, "privileged_state": privileged}

    def _episode(self, rng: jax.Array) -> randomize.EpisodeParams:
        return randomize.sample_episode_params(rng, self.config.randomization, self.config.sim_dt)

    # ---- Brax API ------------------------------------------------------------------------

    def reset(self, rng: jax.Array):
        cfg = self.config
        rng, k_episode, k_noise = jax.random.split(rng, 3)
        phase = jnp.asarray(cfg.init_phase, jnp.float32)
        targets, _, _ = self._phase_targets(phase, jnp.zeros(ACTION_SIZE))
        q0, _ = self.joint_targets(targets)
        qpos, feet = self.standing_start(q0)
        data = self.init_data(qpos, q0)
        episode = self._episode(k_episode)

        trunk = self.trunk_state(data)
        feet_w = self.feet_world(trunk, feet)
        contact = self.foot_contact(data, feet_w)
        sensed = self.sense(q0, trunk, k_noise)
        q_hist = jnp.tile(sensed["q"][None], (cfg.history, 1))
        action = jnp.zeros(ACTION_SIZE)
        priv = randomize.privileged_params(self.sys, self.nominal_sys, episode, cfg.randomization, cfg.sim_dt)
        heading = self.heading(trunk, qpos[0:3])
        obs = self._obs(sensed, q_hist, phase, action, trunk, heading, q0, contact, feet_w, priv)

        resettable = {
            "phase": phase,
            "q_hist": q_hist,
            "feet_prev": feet,
            "ctrl_buffer": jnp.tile(q0[None], (self.ctrl_buffer_len, 1)),
            "last_action": action,
        }
        info = {
            **resettable,
            "initial": dict(resettable),
            "rng": rng,
            "episode": episode,
            "start": qpos[0:3],
            "qpos_init": qpos,
            "targets": targets,
            "episode_step": jnp.zeros((), jnp.int32),
        }
        reward_keys = [f"reward/{k}" for k in cfg.reward.scales]
        metrics = {k: jnp.zeros(()) for k in reward_keys + list(self._metric_names())}
        metrics["x_position"] = qpos[0]
        return base.brax_base.State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

    # ---- the gait's end of an episode (termination: falls, the corridor) --------------------

    def fell(self, trunk: Mapping[str, jax.Array], feet_world: jax.Array) -> jax.Array:
        """Fall flag: trunk too low above the lowest foot, or |roll| / |pitch| too large."""
        t = self.config.termination
        height = trunk["pos"][2] - jnp.min(feet_world[:, 2])
        roll, pitch = trunk["rpy"][0], trunk["rpy"][1]
        return (height < t.min_trunk_height) | (jnp.abs(roll) > t.max_roll) | (jnp.abs(pitch) > t.max_pitch)

    def out_of_corridor(self, trunk: Mapping[str, jax.Array], start: jax.Array) -> jax.Array:
        """Left the corridor along +x: |y - y_start| > corridor_half_width."""
        return jnp.abs(trunk["pos"][1] - start[1]) > self.config.termination.corridor_half_width

    @staticmethod
    def _metric_names() -> tuple[str, ...]:
        return ("x_position", "y_position", "forward_distance", "forward_velocity", "fall", "out_of_corridor",
                "nonfinite", "stamp_consistency", "movement_consistency", "movement_active", "ik_clipped", "phase")

    def step(self, state, action: jax.Array):
        cfg = self.config
        info = self.restart_if_new_episode(state)
        action = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)

        # action -> phase -> foot targets -> joint targets
        scale, offset, rate = map_action(action, cfg.action)
        phase = info["phase"] + cfg.ctrl_dt / self.reference.period * (1.0 + rate)
        phase = jnp.mod(phase, 1.0)
        ref = sample(self.reference, phase)
        targets = foot_targets(self.nominal_feet, ref["foot"], scale, offset)
        q_des, clipped = self.joint_targets(targets)
        ctrl_buffer = base.push_history(info["ctrl_buffer"], q_des)

        # physics (latency, external force and pushes from the episode's parameters)
        episode = info["episode"]
        force = episode.force + randomize.push_force(episode, info["episode_step"], cfg.randomization, cfg.ctrl_dt)
        data = self.physics_step(state.pipeline_state, ctrl_buffer, episode.latency_substeps, force)
        bad = self.nonfinite(data)
        data = self.sanitize(data, bad, info["qpos_init"])

        # measurements
        rng, k_noise = jax.random.split(info["rng"])
        m = self.measure(data, info["feet_prev"], info["q_hist"], k_noise)
        q, trunk, feet, feet_w, contact = m["q"], m["trunk"], m["feet"], m["feet_world"], m["contact"]
        foot_vel_xz, sensed, q_hist = m["foot_vel"], m["sensed"], m["q_hist"]

        fall = self.fell(trunk, feet_w)
        out = self.out_of_corridor(trunk, info["start"])
        done = fall | out | bad

        heading = self.heading(trunk, info["start"])
        quantities = {"trunk": trunk, "heading": heading, "ref": ref, "contact": contact, "foot_vel": foot_vel_xz,
                      "fall": fall, "done": done}
        terms = self._rewards(quantities)
        reward = self.total_reward(terms, bad)

        priv = randomize.privileged_params(self.sys, self.nominal_sys, episode, cfg.randomization, cfg.sim_dt)
        obs = self.clean_obs(self._obs(sensed, q_hist, phase, action, trunk, heading, q, contact, feet_w, priv), bad)

        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics.update({
            "x_position": trunk["pos"][0],
            "y_position": trunk["pos"][1],
            "forward_distance": trunk["pos"][0] - info["start"][0],
            "forward_velocity": trunk["lin_vel"][0],
            "fall": fall.astype(jnp.float32),
            "out_of_corridor": out.astype(jnp.float32),
            "nonfinite": bad.astype(jnp.float32),
            **self.consistency(ref, contact, foot_vel_xz),
            "ik_clipped": jnp.mean(clipped.astype(jnp.float32)),
            "phase": phase,
        })
        metrics = self.finite_metrics(metrics)
        # keep keys that wrappers added (Brax's EvalWrapper puts "reward" in): same pytree in and out
        metrics = {**state.metrics, **metrics}

        carried = {"phase": phase, "q_hist": q_hist, "feet_prev": feet, "ctrl_buffer": ctrl_buffer, "last_action": action}
        new_info = {**info, **carried, "rng": rng, "targets": targets, "episode_step": info["episode_step"] + 1}
        return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done.astype(jnp.float32),
                             metrics=metrics, info=new_info)

    # ---- reward terms (paper section "Consistency Reward"; vian_jax/sim/rewards.py) ------------

    def _reward_lin_velocity(self, s: dict[str, Any]) -> jax.Array:
        """r_lin on the world-frame forward speed (the corridor runs along +x)."""
        return rewards.lin_velocity(s["trunk"]["lin_vel"][0], self.config.reward.target_velocity)

    def _reward_yaw_rate(self, s: dict[str, Any]) -> jax.Array:
        """r_ang on the world-frame yaw rate."""
        return rewards.yaw_rate(s["trunk"]["ang_vel"][2])

    def _reward_body_posture(self, s: dict[str, Any]) -> jax.Array:
        """r_body on the world-frame lateral speed, roll and the yaw relative to the heading command."""
        return rewards.body_posture(s["trunk"]["lin_vel"][1], s["trunk"]["rpy"][0], s["heading"])

    def _reward_stamp(self, s: dict[str, Any]) -> jax.Array:
        """r_f = sum over feet of r_s^i (reference contact d_i vs robot contact p_i)."""
        return jnp.sum(rewards.stamp(s["ref"]["contact"], s["contact"]))

    def _reward_motion(self, s: dict[str, Any]) -> jax.Array:
        """r_g = sum over feet of r_m^i (reference vs robot foot velocity, trunk frame, (x, z))."""
        return jnp.sum(rewards.motion(s["ref"]["foot_vel"], s["foot_vel"], self.config.reward.motion_delta))

    def _reward_termination(self, s: dict[str, Any]) -> jax.Array:
        """1 on the step the robot falls (not in the paper; weight 0 unless configured)."""
        return s["fall"].astype(jnp.float32)
