"""Backflip task (paper: aperiodic motion): the A1 imitates an animal's backflip from its key frames.

Paper: "Reinforcement learning directly outputs the joint angle and time interval in this scenario",
rewarded by r_total = 2 r_a + r_m + r_s. docs/backflip.md has every choice with its reason.

Key-frame plan (built once, from the reference): the clip's key frames t_0 < ... < t_{K-1}
(vian_jax.motion.keyframes, carried in ``Reference.keyframes``) split it into K - 1 segments. Each key frame
gets a nominal joint pose: by default from its role in the animal's motion (stand, crouch, push,
tuck, reach, land, finish; read off the reference's foot contacts by :func:`keyframe_roles`), each role a
robot pose in :class:`BackflipPlanConfig`; with ``plan.source = "video"`` from the video's foot
geometry at the key frame through inverse kinematics (:func:`video_poses`). Segment k lasts
``plan.time_scale * (t_{k+1} - t_k)`` on the robot.

Action (13 values in [-1, 1]; :func:`map_action`): 12 joint-angle targets for the NEXT key frame,
``nominal[next] + a_j * joint_range`` (clipped to the joint ranges), and one value setting the
time interval to it, ``interval = nominal_interval * factor(a_12)`` with factor in
``action.interval_range`` (a = 0 -> 1). Within a segment the progress s advances by
ctrl_dt / interval per control step (so a constant action stretches the segment to exactly the
chosen interval) and the joint targets are ``q_from + s (q_next - q_from)`` (:func:`segment_targets`),
``q_from`` being the targets in force when the previous key frame was reached. At s >= 1 the next
key frame becomes the target. After the last key frame the action sets the final pose directly.
The zero action plays the nominal plan open loop. Position actuators (kp 100 N m/rad, joint damping
as kd, 33.5 N m) track the targets.

beta: the animal's beta is positive head-up (docs/paper.md); the robot's is the same: the angle of
the trunk's x axis above the horizon in the world x-z plane, atan2(x_z, x_x) (nose up > 0), unwrapped
step by step so that a full backward turn reads +2 pi (:func:`unwrap_step`). The reference clock
advances with the segments (video time t_k + s (t_{k+1} - t_k)), so beta_ref(t) is the animal's
angle at the matching point of its motion.

Crash (termination, no pitch termination): any point of the trunk box, hip cylinders, thigh or knee
within ``termination.crash_margin`` of the floor (:func:`body_clearance`), measured geometrically on
the feet-only MJX model (docs/backflip.md has the speed measurement behind this choice).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from vian_jax.motion.reference import Reference, sample
from vian_jax.sim import randomize, rewards
from vian_jax.sim.envs import base
from vian_jax.sim.envs.base import A1EnvConfig, RewardConfig
from vian_jax.sim.randomize import RandomizationConfig
from vian_jax.sim.robot import constants as c, kinematics

_FILE = "vian_jax/tasks/backflip/env.py"
_WHERE = f"{_FILE} BackflipConfig"
_REF_WHERE = f"{_FILE} BackflipEnv(reference=...)"

#: Action layout: 12 joint targets of the next key frame (JOINT_NAMES order), then the interval.
ACTION_JOINTS = slice(0, 12)
ACTION_INTERVAL = 12
ACTION_SIZE = 13

#: Key-frame roles, in the order a flip goes through them (see :func:`keyframe_roles`).
ROLES: tuple[str, ...] = ("stand", "crouch", "push", "tuck", "reach", "land", "finish")

TWO_PI = 2.0 * math.pi
#: Slack on reaching a key frame (float32 sums of dt / interval fall short of 1 by round-off).
_CLOCK_EPS = 1e-4


# --------------------------------------------------------------------------------------------
# Configuration.


@dataclasses.dataclass
class BackflipPlanConfig:
    """The nominal key-frame plan (what the zero action plays).

    Role poses are (front thigh, front knee, rear thigh, rear knee) [rad], abduction 0, the same on
    both sides (thigh positive = swung backwards, knee negative = bent). The values were found by a
    search in the plain MuJoCo C engine on the full-collision model (docs/backflip.md), with the
    video's key-frame roles and relative timing fixed.
    """

    source: str = "roles"
    """Nominal poses from the key frames' roles ('roles') or from the video's foot geometry through IK ('video')."""
    time_scale: float = 0.449
    """Robot segment duration / video segment duration [-] (the A1 is smaller and faster than a dog)."""
    stand: tuple[float, float, float, float] = (0.9, -1.8, 0.9, -1.8)
    """The first key frame: the standing pose the episode starts in [rad]."""
    crouch: tuple[float, float, float, float] = (1.654, -2.323, 1.972, -2.259)
    """Key frames with all feet down before take-off (the animal's crouch) [rad]."""
    push: tuple[float, float, float, float] = (0.444, -1.129, 1.247, -2.423)
    """Key frames before take-off with some feet up (the animal's push-off) [rad]."""
    tuck: tuple[float, float, float, float] = (1.64, -1.132, 1.433, -1.671)
    """Key frames in the air followed by another one in the air (the animal's tuck) [rad]."""
    reach: tuple[float, float, float, float] = (-0.485, -0.983, 2.724, -0.938)
    """The last key frame in the air (the animal reaches for the ground) [rad]."""
    land: tuple[float, float, float, float] = (0.909, -1.669, 1.032, -1.489)
    """Key frames after touch-down, before the last (the animal absorbs the landing) [rad]."""
    finish: tuple[float, float, float, float] = (0.886, -2.071, 1.514, -1.687)
    """The last key frame: standing with the rear feet further back than in 'stand' (holds the landing's backward pitch) [rad]."""
    video_gain: tuple[float, float] = (1.5, 2.0)
    """source='video': gain on the reference's (forward, height) foot displacement from its first frame [-]."""


@dataclasses.dataclass
class BackflipActionConfig:
    """Bounds of the action; a = 0 maps to the nominal pose and the nominal interval exactly."""

    joint_range: tuple[float, float, float] = (0.1, 0.3, 0.3)
    """Largest change of the key-frame targets from the nominal pose per joint kind (abduction, thigh, knee) [rad]."""
    interval_range: tuple[float, float] = (0.5, 2.0)
    """Range of the factor on the nominal segment duration [-] (must contain 1, > 0)."""


@dataclasses.dataclass
class BackflipRewardConfig(RewardConfig):
    """Reward weights (paper: 2 r_a + r_m + r_s) and parameters of the shaping terms."""

    scales: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"angle": 2.0, "motion": 0.25, "stamp": 1.0, "upright": 1.0, "termination": -20.0,
                                 "rotation": 2.0}
    )
    """Weight per term; each key needs a method BackflipEnv._reward_<key>.

    Paper terms: angle (r_a), motion (r_m = sum over feet; paper weight 1, here 0.25: its speed-free
    cosine paid foot motions without a flip in the CPU runs of docs/backflip.md), stamp (r_s = sum
    over feet). Shaping
    (not in the paper, switch off with weight 0 or by removing the key): upright (after landing),
    termination (1 on a crash), rotation (progress of the turn; without it PPO drifted away from
    flipping in the CPU runs of docs/backflip.md), alive (1 per step), energy (sum of tau^2).
    """
    upright_sigma: float = 0.4
    """Width of the upright bonus exp(-(tilt / sigma)^2) after landing [rad]."""
    reference_clock: str = "time"
    """Clock of the reference the rewards and the observation's beta_ref use: 'time' (elapsed time /
    plan.time_scale, whatever intervals the policy picks) or 'plan' (the policy's key-frame clock:
    slowing it down holds beta_ref at 0 and pays a robot that never flips; docs/backflip.md)."""


@dataclasses.dataclass
class BackflipTerminationConfig:
    """When an episode ends early: only on a body-ground crash (no pitch limit: it must turn)."""

    crash_margin: float = 0.0
    """Crash when a trunk/hip/thigh/knee point is closer than this to the floor [m] (0 = touching)."""


@dataclasses.dataclass
class BackflipSuccessConfig:
    """The success detector (:func:`success_update`)."""

    rotation_tolerance: float = 0.5
    """The turn counts when the unwrapped pitch reaches 2 pi - this [rad]."""
    upright_pitch: float = 0.6
    """Upright after landing: |beta - 2 pi| below this [rad]."""
    upright_roll: float = 0.5
    """Upright after landing: |roll| below this [rad]."""
    min_height: float = 0.12
    """Upright after landing: trunk origin at least this above the floor [m]."""
    hold_time: float = 1.0
    """Time to stay upright after landing [s]."""


@dataclasses.dataclass
class BackflipConfig(A1EnvConfig):
    """Configuration of the backflip task: the shared fields (`A1EnvConfig`) on flat ground, and the backflip's own."""

    scene: str = "flat"
    """The ground: a scene of vian_jax.sim.robot.scenes.SCENES ('flat': feet-only contacts + geometric crash check)."""
    contact_threshold: float = 0.005
    """A foot touches when its clearance (or contact distance) is below this [m]."""
    solver_iterations: int = 2
    """MuJoCo solver iterations in MJX (the model file has 1; landings need a bit more) [-]."""
    solver_ls_iterations: int = 5
    """MuJoCo line-search iterations [-]."""
    plan: BackflipPlanConfig = dataclasses.field(default_factory=BackflipPlanConfig)
    """The nominal key-frame plan."""
    action: BackflipActionConfig = dataclasses.field(default_factory=BackflipActionConfig)
    """Action bounds."""
    reward: BackflipRewardConfig = dataclasses.field(default_factory=BackflipRewardConfig)
    """Reward weights and parameters."""
    termination: BackflipTerminationConfig = dataclasses.field(default_factory=BackflipTerminationConfig)
    """Crash detection."""
    success: BackflipSuccessConfig = dataclasses.field(default_factory=BackflipSuccessConfig)
    """Success detection."""
    randomization: RandomizationConfig = dataclasses.field(default_factory=RandomizationConfig)
    """Domain randomization rows (paper Table I; terrain steps stay off: it flips on flat ground)."""

    where: ClassVar[str] = _WHERE

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.plan.source not in ("roles", "video"):
            raise ValueError(f"{_WHERE}.plan.source: expected 'roles' or 'video', got {self.plan.source!r}")
        if not self.plan.time_scale > 0:
            raise ValueError(f"{_WHERE}.plan.time_scale: expected > 0, got {self.plan.time_scale!r}")
        lo, hi = self.action.interval_range
        if not 0.0 < lo <= 1.0 <= hi:
            raise ValueError(f"{_WHERE}.action.interval_range: expected 0 < low <= 1 <= high, got {self.action.interval_range!r}")
        if any(r < 0 for r in self.action.joint_range):
            raise ValueError(f"{_WHERE}.action.joint_range: expected values >= 0 [rad], got {self.action.joint_range!r}")
        if self.solver_iterations < 1 or self.solver_ls_iterations < 1:
            raise ValueError(f"{_WHERE}.solver_iterations / solver_ls_iterations: expected >= 1")
        if self.reward.reference_clock not in ("time", "plan"):
            raise ValueError(f"{_WHERE}.reward.reference_clock: expected 'time' or 'plan', got {self.reward.reference_clock!r}")
        if self.success.hold_time <= 0:
            raise ValueError(f"{_WHERE}.success.hold_time: expected > 0 s, got {self.success.hold_time!r}")


# --------------------------------------------------------------------------------------------
# The key-frame plan (numpy, built once from the reference).


def keyframe_roles(contact: np.ndarray, keyframes: np.ndarray) -> tuple[str, ...]:
    """The role of each key frame in the animal's flip, from the reference contacts d_i (n, 4).

    Take-off is the first sample with all four feet up, landing the first sample after it with a
    foot down. First key frame: 'stand', last: 'finish'; before take-off: 'crouch' with all feet
    down, else 'push'; in the air: 'reach' when the next key frame comes at or after landing, else
    'tuck'; after landing: 'land'. Raises when the clip has no flight phase (not a flip).
    """
    contact = np.asarray(contact) > 0.5
    keys = np.asarray(keyframes, dtype=np.int64)
    if keys.ndim != 1 or keys.size < 3:
        raise ValueError(f"{_REF_WHERE}: reference.keyframes must hold at least 3 key frames, got {keys.tolist()}")
    airborne = ~np.any(contact, axis=-1)
    if not airborne.any():
        raise ValueError(f"{_REF_WHERE}: reference.contact has no sample with all four feet up; expected a flip with a flight phase")
    takeoff = int(np.argmax(airborne))
    down_after = np.nonzero(~airborne[takeoff:])[0]
    landing = takeoff + int(down_after[0]) if down_after.size else contact.shape[0]
    roles = []
    for j, k in enumerate(keys):
        if j == 0:
            roles.append("stand")
        elif j == keys.size - 1:
            roles.append("finish")
        elif k < takeoff:
            roles.append("crouch" if contact[k].all() else "push")
        elif k < landing:
            roles.append("reach" if keys[j + 1] >= landing else "tuck")
        else:
            roles.append("land")
    return tuple(roles)


def role_pose(values: tuple[float, float, float, float]) -> np.ndarray:
    """(12,) joint angles of a role pose (front thigh, front knee, rear thigh, rear knee), abduction 0."""
    ft, fk, rt, rk = (float(v) for v in values)
    front, rear = [0.0, ft, fk], [0.0, rt, rk]
    return np.array(front + front + rear + rear, dtype=np.float32)


def video_poses(ref: Reference, gain: tuple[float, float]) -> np.ndarray:
    """(K, 12) key-frame poses from the video's foot geometry: IK of the standing feet displaced by
    ``gain * (foot[k] - foot[first key frame])`` along (forward, height) in the trunk frame."""
    keys = np.asarray(ref.keyframes)
    foot = np.asarray(ref.foot, dtype=np.float64)
    disp = (foot[keys] - foot[keys[0]]) * np.asarray(gain, dtype=np.float64)
    nominal = np.asarray(kinematics.feet_fk(jnp.asarray(c.NOMINAL_JOINTS, jnp.float32)), dtype=np.float64)
    targets = nominal[None] + np.stack([disp[..., 0], np.zeros_like(disp[..., 0]), disp[..., 1]], axis=-1)
    q, _ = kinematics.feet_ik(jnp.asarray(targets, jnp.float32))
    return np.asarray(q, dtype=np.float32)


@dataclasses.dataclass(frozen=True)
class KeyframePlan:
    """The nominal plan: poses, robot and video times of the key frames (numpy; see module docstring)."""

    poses: np.ndarray
    """(K, 12) nominal joint targets at each key frame [rad]."""
    intervals: np.ndarray
    """(K - 1,) nominal robot duration of each segment [s]."""
    video_times: np.ndarray
    """(K,) key-frame times in the clip [s]."""
    roles: tuple[str, ...]
    """Role of each key frame."""

    @property
    def size(self) -> int:
        return int(self.poses.shape[0])


def build_plan(ref: Reference, cfg: BackflipPlanConfig, ctrl_lo: np.ndarray, ctrl_hi: np.ndarray) -> KeyframePlan:
    """The nominal key-frame plan of ``ref`` (roles, poses clipped to the joint ranges, durations)."""
    keys = np.asarray(ref.keyframes, dtype=np.int64)
    roles = keyframe_roles(np.asarray(ref.contact), keys)
    if cfg.source == "roles":
        poses = np.stack([role_pose(getattr(cfg, r)) for r in roles])
    else:
        poses = video_poses(ref, cfg.video_gain)
    poses = np.clip(poses, ctrl_lo, ctrl_hi).astype(np.float32)
    times = keys.astype(np.float64) * float(ref.dt)
    intervals = np.diff(times) * float(cfg.time_scale)
    if np.any(intervals <= 0):
        raise ValueError(f"{_REF_WHERE}: reference.keyframes must increase strictly, got {keys.tolist()}")
    return KeyframePlan(poses=poses, intervals=intervals.astype(np.float32), video_times=times.astype(np.float32), roles=roles)


# --------------------------------------------------------------------------------------------
# Pure parts of the action, the clock, the angle and the success detector.


def map_action(action: jax.Array, cfg: BackflipActionConfig) -> tuple[jax.Array, jax.Array]:
    """Splits an action (13,) in [-1, 1] into joint offsets (12,) [rad] and the interval factor ()."""
    action = jnp.clip(jnp.asarray(action), -1.0, 1.0)
    per_joint = jnp.tile(jnp.asarray(cfg.joint_range, jnp.float32), 4)
    offsets = action[..., ACTION_JOINTS] * per_joint
    factor = base.unit_interval_map(action[..., ACTION_INTERVAL], cfg.interval_range, 1.0)
    return offsets, factor


def segment_targets(q_from: jax.Array, q_next: jax.Array, s: jax.Array) -> jax.Array:
    """Joint targets inside a segment: q_from + s (q_next - q_from), s clipped to [0, 1]."""
    s = jnp.clip(s, 0.0, 1.0)
    return q_from + s * (q_next - q_from)


def advance_clock(seg: jax.Array, s: jax.Array, dt: float, interval: jax.Array, num_keys: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One control step of the key-frame clock.

    ``seg`` (int) is the index of the key frame being approached (1 .. K-1; K once the last one is
    reached), ``s`` the progress in its segment. Advances s by dt / interval; returns the new
    (seg, s, reached) where ``reached`` is True when the key frame ``seg`` was reached in this step
    (then seg moves on and s keeps the overshoot).
    """
    active = seg < num_keys
    s_new = jnp.where(active, s + dt / interval, 0.0)
    reached = active & (s_new >= 1.0 - _CLOCK_EPS)
    seg_new = jnp.where(reached, seg + 1, seg)
    s_new = jnp.where(reached, jnp.where(seg_new < num_keys, s_new - 1.0, 0.0), s_new)
    return seg_new, s_new, reached


def video_time(seg: jax.Array, s: jax.Array, video_times: jax.Array) -> jax.Array:
    """Reference clock [s]: t_{seg-1} + s (t_seg - t_{seg-1}); the clip's end after the last key frame."""
    k = video_times.shape[0]
    i = jnp.clip(seg, 1, k - 1)
    t = video_times[i - 1] + jnp.clip(s, 0.0, 1.0) * (video_times[i] - video_times[i - 1])
    return jnp.where(seg >= k, video_times[-1], t)


def elapsed_video_time(elapsed: jax.Array, time_scale: float, video_times: jax.Array) -> jax.Array:
    """Reference clock on elapsed time [s]: t_0 + elapsed / time_scale, held at the last key frame's time."""
    return jnp.minimum(video_times[0] + elapsed / time_scale, video_times[-1])


def pitch_angle(rot: jax.Array) -> jax.Array:
    """The robot's beta: angle of the trunk's x axis above the horizon in the world x-z plane, nose up > 0 [rad]."""
    return jnp.arctan2(rot[2, 0], rot[0, 0])


def unwrap_step(beta_cum: jax.Array, beta_now: jax.Array) -> jax.Array:
    """Unwrapped angle: beta_cum plus the change to beta_now taken in (-pi, pi]."""
    delta = jnp.mod(beta_now - beta_cum + jnp.pi, TWO_PI) - jnp.pi
    return beta_cum + delta


def tilt_from_upright(beta_cum: jax.Array, roll: jax.Array) -> jax.Array:
    """Distance from the upright pose after a full turn: sqrt((beta - 2 pi)^2 + roll^2) [rad]."""
    return jnp.sqrt(jnp.square(beta_cum - TWO_PI) + jnp.square(roll))


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class FlipProgress:
    """State of the success detector (all scalars)."""

    max_rotation: jax.Array
    """Largest unwrapped pitch so far [rad]."""
    airborne: jax.Array
    """1 once all feet have left the ground after the turn passed pi (the flip's flight)."""
    landed: jax.Array
    """1 from the first foot contact after that flight."""
    upright_time: jax.Array
    """Time upright without a break since landing [s]."""
    success: jax.Array
    """1 once the turn, the landing and hold_time upright are all done, without a crash before."""
    crashed: jax.Array
    """1 once a crash happened."""


def initial_progress() -> FlipProgress:
    """The detector's state at the start of an episode."""
    z = jnp.zeros(())
    return FlipProgress(max_rotation=z, airborne=z, landed=z, upright_time=z, success=z, crashed=z)


def success_update(p: FlipProgress, beta_cum: jax.Array, roll: jax.Array, height: jax.Array, any_foot: jax.Array,
                   crash: jax.Array, dt: float, cfg: BackflipSuccessConfig) -> tuple[FlipProgress, jax.Array]:
    """One step of the success detector; returns the new state and the landing flag of this step.

    Success: the unwrapped pitch reached 2 pi - rotation_tolerance, the robot landed on its feet (a
    foot touching after a flight; any crash ends the episode and blocks success), and it then stayed
    upright (|beta - 2 pi| < upright_pitch, |roll| < upright_roll, trunk higher than min_height)
    for hold_time without a break. The flag latches.
    """
    max_rot = jnp.maximum(p.max_rotation, beta_cum)
    flight = (p.airborne > 0) | ((any_foot < 0.5) & (max_rot > jnp.pi))
    landing = flight & (p.landed < 0.5) & (any_foot > 0.5)
    landed = (p.landed > 0) | landing
    upright = (jnp.abs(beta_cum - TWO_PI) < cfg.upright_pitch) & (jnp.abs(roll) < cfg.upright_roll) & (height > cfg.min_height)
    timer = jnp.where(landed & upright, p.upright_time + dt, 0.0)
    crashed = (p.crashed > 0) | crash
    turned = max_rot >= TWO_PI - cfg.rotation_tolerance
    done = turned & landed & (timer >= cfg.hold_time - 1e-6) & ~crashed
    success = (p.success > 0) | done
    f = lambda b: b.astype(jnp.float32)  # noqa: E731
    new = FlipProgress(max_rotation=max_rot, airborne=f(flight), landed=f(landed), upright_time=timer,
                       success=f(success), crashed=f(crashed))
    return new, landing


# --------------------------------------------------------------------------------------------
# Body-ground clearance (the crash check).


def _box_corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float32)
    return signs * half[None].astype(np.float32)


def body_clearance(xpos: jax.Array, xmat: jax.Array, ids: dict[str, Any]) -> jax.Array:
    """Lowest height above the floor (z = 0) of the robot's non-foot shapes [m]: trunk box corners,
    hip cylinders (lowest rim point), thigh capsules (both ends) and the knees.

    ``xpos`` (nbody, 3) and ``xmat`` (nbody, 3, 3) from mjx.Data; ``ids`` from :meth:`BackflipEnv`.
    """
    trunk = ids["trunk"]
    corners = xpos[trunk] + ids["trunk_corners"] @ xmat[trunk].T
    lowest = [jnp.min(corners[:, 2])]
    hips = ids["hips"]
    axis = xmat[hips][:, :, 1]  # hip cylinders lie along the body y axis
    az = jnp.abs(axis[:, 2])
    rim = ids["hip_radius"] * jnp.sqrt(jnp.clip(1.0 - az * az, 0.0, 1.0)) + ids["hip_half_length"] * az
    lowest.append(jnp.min(xpos[hips][:, 2] - rim))
    lowest.append(jnp.min(xpos[ids["thighs"]][:, 2]) - ids["thigh_radius"])
    lowest.append(jnp.min(xpos[ids["calves"]][:, 2]) - ids["thigh_radius"])
    return jnp.min(jnp.stack(lowest))


# --------------------------------------------------------------------------------------------
# The environment.


def _check_reference(ref: Reference) -> None:
    if not isinstance(ref, Reference):
        raise TypeError(f"{_REF_WHERE}: expected a vian_jax.motion.reference.Reference, got {type(ref).__name__}")
    if ref.periodic:
        raise ValueError(f"{_REF_WHERE}: the backflip task needs an aperiodic reference (reference.periodic is True); "
                         "build it with vian_jax.motion.reference.build_aperiodic_reference")
    n = ref.foot.shape[0]
    shapes = {"foot": (n, 4, 2), "contact": (n, 4), "foot_vel": (n, 4, 2), "beta": (n,)}
    for name, shape in shapes.items():
        got = tuple(np.shape(getattr(ref, name)))
        if got != shape:
            raise ValueError(f"{_REF_WHERE}: reference.{name} must have shape {shape}, got {got}")
    if not float(ref.period) > 0:
        raise ValueError(f"{_REF_WHERE}: reference.period must be > 0 s, got {float(ref.period)}")
    for name in ("foot", "contact", "foot_vel", "beta"):
        if not np.all(np.isfinite(np.asarray(getattr(ref, name)))):
            raise ValueError(f"{_REF_WHERE}: reference.{name} has non-finite values")
    keys = np.asarray(ref.keyframes)
    if keys.ndim != 1 or keys.size < 3 or keys.min() < 0 or keys.max() >= n:
        raise ValueError(f"{_REF_WHERE}: reference.keyframes must be (k >= 3,) sample indices in 0..{n - 1}, got {keys.tolist()}")


def default_reference() -> Reference:
    """The built-in backflip clip's reference (vian_jax.examples 'backflip', key frames by vian_jax.motion.keyframes)."""
    from vian_jax.examples import load_example
    from vian_jax.motion.keypoints import body_frame
    from vian_jax.motion.reference import build_aperiodic_reference

    return build_aperiodic_reference(body_frame(load_example("backflip")))


class BackflipEnv(base.A1Env):
    """Backflip from key frames on MJX (Brax env). Observation: dict with 'state' and 'privileged_state'."""

    config_where = _WHERE

    def __init__(self, config: BackflipConfig | None = None, reference: Reference | None = None, mj_model=None):
        self.config = BackflipConfig() if config is None else config
        if not isinstance(self.config, BackflipConfig):
            raise TypeError(f"{_WHERE}: expected a BackflipConfig, got {type(self.config).__name__}")
        cfg = self.config
        if cfg.randomization.for_scene(cfg.scene).on("terrain_steps"):
            raise ValueError(f"{_WHERE}.randomization.terrain_steps: the backflip is on flat ground; switch the row off")
        reference = default_reference() if reference is None else reference
        _check_reference(reference)
        if mj_model is None:
            from vian_jax.sim.robot import scenes

            mj_model = scenes.get(cfg.scene).training_model()
        mj_model.opt.iterations = cfg.solver_iterations
        mj_model.opt.ls_iterations = cfg.solver_ls_iterations
        super().__init__(mj_model)

        self.plan = build_plan(reference, cfg.plan, np.asarray(self.ctrl_lo), np.asarray(self.ctrl_hi))
        self.reference = jax.tree_util.tree_map(lambda x: jnp.asarray(x), reference)
        self.num_keys = self.plan.size
        self._poses = jnp.asarray(self.plan.poses)
        self._intervals = jnp.asarray(self.plan.intervals)
        self._video_times = jnp.asarray(self.plan.video_times)
        self._ids = self._body_ids(self.mj_model)
        h = cfg.history
        self.state_size = 12 * h + 3 + 3 + 12 + 3 + self.num_keys + 1 + 12 + ACTION_SIZE
        self.privileged_size = self.state_size + 12 + 3 + 3 + 3 + 1 + 4 + 1 + 1 + len(randomize.PRIVILEGED_NAMES)

    @staticmethod
    def _body_ids(m: mujoco.MjModel) -> dict[str, Any]:
        bid = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        gid = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
        box = m.geom_size[gid(c.TRUNK_GEOM)]
        hip_geom = gid(f"{c.LEG_NAMES[0]}_hip_cylinder")
        thigh_geom = gid(f"{c.LEG_NAMES[0]}_thigh_capsule")
        if min(hip_geom, thigh_geom) < 0:
            raise ValueError(f"{_FILE}: the scene lacks the hip/thigh shapes needed by the crash check")
        return {
            "trunk": bid(c.ROOT_BODY),
            "trunk_corners": jnp.asarray(_box_corners(np.asarray(box))),
            "hips": np.array([bid(f"{leg}_hip") for leg in c.LEG_NAMES]),
            "thighs": np.array([bid(f"{leg}_thigh") for leg in c.LEG_NAMES]),
            "calves": np.array([bid(f"{leg}_calf") for leg in c.LEG_NAMES]),
            "hip_radius": float(m.geom_size[hip_geom, 0]),
            "hip_half_length": float(m.geom_size[hip_geom, 1]),
            "thigh_radius": float(m.geom_size[thigh_geom, 0]),
        }

    # ---- sizes ---------------------------------------------------------------------------

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

    @property
    def observation_size(self) -> dict[str, tuple[int]]:
        return {"state": (self.state_size,), "privileged_state": (self.privileged_size,)}

    @property
    def nominal_duration(self) -> float:
        """Duration of the nominal plan (all segments at factor 1) [s]."""
        return float(np.sum(self.plan.intervals))

    # ---- pieces --------------------------------------------------------------------------

    def _episode(self, rng: jax.Array) -> randomize.EpisodeParams:
        return randomize.sample_episode_params(rng, self.config.randomization, self.config.sim_dt)

    def _clock_features(self, seg: jax.Array, s: jax.Array) -> jax.Array:
        onehot = jax.nn.one_hot(jnp.clip(seg, 0, self.num_keys - 1), self.num_keys) * (seg < self.num_keys)
        return jnp.concatenate([onehot, jnp.clip(s, 0.0, 1.0)[None]])

    def _obs(self, sensed, q_hist, seg, s, beta_cum, q_next_nominal, action, trunk, clean, contact, clearance,
             beta_ref, priv_params):
        stand = jnp.asarray(c.NOMINAL_JOINTS, jnp.float32)
        state = jnp.concatenate([
            (q_hist - stand).reshape(-1),
            sensed["gravity"],
            sensed["gyro"],
            sensed["feet"].reshape(-1),
            jnp.stack([beta_cum / TWO_PI, jnp.sin(beta_cum), jnp.cos(beta_cum)]),
            self._clock_features(seg, s),
            q_next_nominal - stand,
            action,
        ])
        privileged = jnp.concatenate([
            state,
            clean - stand,
            trunk["gyro"],
            trunk["gravity"],
            trunk["lin_vel_body"],
            trunk["pos"][2:3],
            contact,
            clearance[None],
            beta_ref[None],
            priv_params,
        ])
        return {"state": state, "privileged_state": privileged}

    def _next_nominal(self, seg: jax.Array) -> jax.Array:
        return self._poses[jnp.clip(seg, 0, self.num_keys - 1)]

    def _initial_carry(self, q0: jax.Array, history: int) -> dict[str, Any]:
        return {
            "seg": jnp.ones((), jnp.int32),
            "s": jnp.zeros(()),
            "q_from": q0,
            "q_hist": jnp.tile(q0[None], (history, 1)),
            "feet_prev": kinematics.feet_fk(q0),
            "ctrl_buffer": jnp.tile(q0[None], (self.ctrl_buffer_len, 1)),
            "last_action": jnp.zeros(ACTION_SIZE),
            "beta_cum": jnp.zeros(()),
            "progress": initial_progress(),
        }

    # ---- Brax API ------------------------------------------------------------------------

    def reset(self, rng: jax.Array):
        cfg = self.config
        rng, k_episode, k_noise = jax.random.split(rng, 3)
        q0 = self._poses[0]
        qpos, feet = self.standing_start(q0)
        data = self.init_data(qpos, q0)
        episode = self._episode(k_episode)

        trunk = self.trunk_state(data)
        feet_w = self.feet_world(trunk, feet)
        contact = self.foot_contact(data, feet_w)
        clearance = body_clearance(data.xpos, data.xmat, self._ids)
        sensed = self.sense(q0, trunk, k_noise)
        carry = self._initial_carry(q0, cfg.history)
        carry["q_hist"] = jnp.tile(sensed["q"][None], (cfg.history, 1))
        beta_ref = sample(self.reference, jnp.zeros(()))["beta"]
        priv = randomize.privileged_params(self.sys, self.nominal_sys, episode, cfg.randomization, cfg.sim_dt)
        obs = self._obs(sensed, carry["q_hist"], carry["seg"], carry["s"], carry["beta_cum"], self._next_nominal(carry["seg"]),
                        carry["last_action"], trunk, q0, contact, clearance, beta_ref, priv)
        info = {**carry, "initial": dict(carry), "rng": rng, "episode": episode, "qpos_init": qpos, "targets": q0,
                "episode_step": jnp.zeros((), jnp.int32)}
        reward_keys = [f"reward/{k}" for k in cfg.reward.scales]
        metrics = {k: jnp.zeros(()) for k in reward_keys + list(self.metric_names())}
        metrics["trunk_height"] = qpos[2]
        metrics["keyframe"] = jnp.ones(())
        return base.brax_base.State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

    @staticmethod
    def metric_names() -> tuple[str, ...]:
        """Names of the per-step metrics (besides reward/<key>)."""
        return ("pitch_rotation", "max_rotation", "beta_ref", "angle_error", "angle_consistency", "crash", "landed",
                "landing", "upright_time", "success", "tilt", "roll", "keyframe", "segment_progress", "video_time",
                "reference_time", "interval_factor", "trunk_height", "x_position", "y_position", "body_clearance", "nonfinite",
                "stamp_consistency", "movement_consistency", "movement_active", "torque_sq")

    def step(self, state, action: jax.Array):
        cfg = self.config
        data0 = state.pipeline_state
        # Brax's auto-reset puts back the first physics state but not the info: where a new episode
        # has begun, the carried values, the per-episode rows and the step counter start over.
        carried = info = self.restart_if_new_episode(state)
        rng, k_noise = jax.random.split(info["rng"])
        episode = info["episode"]

        action = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)
        offsets, factor = map_action(action, cfg.action)

        # key-frame clock and joint targets
        seg, s = carried["seg"], carried["s"]
        interval = self._intervals[jnp.clip(seg - 1, 0, self.num_keys - 2)] * factor
        q_next = jnp.clip(self._next_nominal(seg) + offsets, self.ctrl_lo, self.ctrl_hi)
        seg_new, s_new, reached = advance_clock(seg, s, cfg.ctrl_dt, interval, self.num_keys)
        in_segment = segment_targets(carried["q_from"], q_next, jnp.where(reached, 1.0, s_new))
        q_des = jnp.where(seg < self.num_keys, in_segment, q_next)
        q_from = jnp.where(reached, q_next, carried["q_from"])
        ctrl_buffer = base.push_history(carried["ctrl_buffer"], q_des)
        tau_video = video_time(seg_new, s_new, self._video_times)
        episode_step = info["episode_step"] + 1
        tau_ref = tau_video if cfg.reward.reference_clock == "plan" else elapsed_video_time(
            episode_step * cfg.ctrl_dt, cfg.plan.time_scale, self._video_times)
        ref = sample(self.reference, tau_ref / self.reference.period)

        # physics
        data = self.physics_step(data0, ctrl_buffer, episode.latency_substeps, episode.force)
        bad = self.nonfinite(data)
        data = self.sanitize(data, bad, info["qpos_init"])

        # measurements
        m = self.measure(data, carried["feet_prev"], carried["q_hist"], k_noise)
        q, trunk, feet, contact = m["q"], m["trunk"], m["feet"], m["contact"]
        foot_vel_xz, sensed, q_hist = m["foot_vel"], m["sensed"], m["q_hist"]
        beta_cum = unwrap_step(carried["beta_cum"], pitch_angle(trunk["rot"]))
        roll = trunk["rpy"][0]
        clearance = body_clearance(data.xpos, data.xmat, self._ids)
        crash = clearance < cfg.termination.crash_margin
        progress, landing = success_update(carried["progress"], beta_cum, roll, trunk["pos"][2], jnp.max(contact),
                                           crash, cfg.ctrl_dt, cfg.success)
        done = crash | bad
        torque = data.actuator_force

        quantities = {"beta_ref": ref["beta"], "beta": beta_cum, "ref": ref, "contact": contact, "foot_vel": foot_vel_xz,
                      "crash": crash, "progress": progress, "roll": roll, "torque": torque}
        terms = self._rewards(quantities)
        reward = self.total_reward(terms, bad)

        priv = randomize.privileged_params(self.sys, self.nominal_sys, episode, cfg.randomization, cfg.sim_dt)
        obs = self._obs(sensed, q_hist, seg_new, s_new, beta_cum, self._next_nominal(seg_new), action, trunk, q,
                        contact, clearance, ref["beta"], priv)
        obs = self.clean_obs(obs, bad)

        f = lambda b: jnp.asarray(b, jnp.float32)  # noqa: E731
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics.update({
            "pitch_rotation": beta_cum,
            "max_rotation": progress.max_rotation,
            "beta_ref": ref["beta"],
            "angle_error": jnp.abs(ref["beta"] - beta_cum),
            "angle_consistency": rewards.angle(ref["beta"], beta_cum),
            "crash": f(crash),
            "landed": progress.landed,
            "landing": f(landing),
            "upright_time": progress.upright_time,
            "success": progress.success,
            "tilt": tilt_from_upright(beta_cum, roll),
            "roll": roll,
            "keyframe": f(seg_new),
            "segment_progress": s_new,
            "video_time": tau_video,
            "reference_time": tau_ref,
            "interval_factor": factor,
            "trunk_height": trunk["pos"][2],
            "x_position": trunk["pos"][0],
            "y_position": trunk["pos"][1],
            "body_clearance": clearance,
            "nonfinite": f(bad),
            **self.consistency(ref, contact, foot_vel_xz),
            "torque_sq": jnp.sum(jnp.square(torque)),
        })
        metrics = self.finite_metrics(metrics)

        new_carry = {"seg": seg_new, "s": s_new, "q_from": q_from, "q_hist": q_hist, "feet_prev": feet,
                     "ctrl_buffer": ctrl_buffer, "last_action": action, "beta_cum": beta_cum, "progress": progress}
        new_info = {**info, **new_carry, "rng": rng, "episode": episode, "targets": q_des,
                    "episode_step": episode_step}
        return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done.astype(jnp.float32),
                             metrics=metrics, info=new_info)

    # ---- reward terms (paper: 2 r_a + r_m + r_s; shaping documented in docs/backflip.md) -----

    def _reward_angle(self, s: dict[str, Any]) -> jax.Array:
        """r_a = exp(-5 (beta_ref - beta)^2), beta the robot's unwrapped pitch (nose up > 0)."""
        return rewards.angle(s["beta_ref"], s["beta"])

    def _reward_motion(self, s: dict[str, Any]) -> jax.Array:
        """r_m = sum over feet of the motion consistency (reference vs robot foot velocity, trunk frame, (x, z))."""
        return jnp.sum(rewards.motion(s["ref"]["foot_vel"], s["foot_vel"], self.config.reward.motion_delta))

    def _reward_stamp(self, s: dict[str, Any]) -> jax.Array:
        """r_s = sum over feet of the stamp consistency (reference contact d_i vs robot contact p_i)."""
        return jnp.sum(rewards.stamp(s["ref"]["contact"], s["contact"]))

    def _reward_upright(self, s: dict[str, Any]) -> jax.Array:
        """Shaping: after landing, exp(-(tilt / sigma)^2) with tilt = sqrt((beta - 2 pi)^2 + roll^2)."""
        tilt = tilt_from_upright(s["beta"], s["roll"])
        return s["progress"].landed * jnp.exp(-jnp.square(tilt / self.config.reward.upright_sigma))

    def _reward_termination(self, s: dict[str, Any]) -> jax.Array:
        """Shaping: 1 on the step of a crash (use a negative weight)."""
        return s["crash"].astype(jnp.float32)

    def _reward_alive(self, s: dict[str, Any]) -> jax.Array:
        """Shaping: 1 per step."""
        return jnp.ones(())

    def _reward_rotation(self, s: dict[str, Any]) -> jax.Array:
        """Shaping: progress of the turn, clip(beta, 0, 2 pi) / (2 pi)."""
        return jnp.clip(s["beta"], 0.0, TWO_PI) / TWO_PI

    def _reward_energy(self, s: dict[str, Any]) -> jax.Array:
        """Shaping: sum of squared actuator torques [N^2 m^2] (use a small negative weight)."""
        return jnp.sum(jnp.square(s["torque"]))

