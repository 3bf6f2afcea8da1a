"""The backflip's deployed controller: NumPy and onnxruntime only (no JAX, no MJX, no MuJoCo).

`vian_jax.sim.deploy.Controller.load(run_dir)` returns it for a task=backflip run folder (its
policy_deploy.json names this class). It repeats what the backflip env (`vian_jax.tasks.backflip.env`)
does between two physics steps: joint history, gravity and gyro, FK feet, the unwrapped pitch from
the IMU, the key-frame clock, the next nominal pose, last action; and maps the 13 actions to the next
key frame's joint targets and the segment's interval (docs/backflip.md, docs/deploy.md).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from vian_jax.sim import deploy

TWO_PI = 2.0 * np.pi
_CLOCK_EPS = 1e-4  #: vian_jax.tasks.backflip.env._CLOCK_EPS (slack on reaching a key frame)
_MAX_JOINT_OFFSET = 1.0  #: [rad] the action's joint offsets (action.joint_range; the env's: 0.1, 0.3, 0.3)


@dataclasses.dataclass
class FlipCommand:
    """What the backflip controller sends to the motors, with its clock for logs."""

    q: np.ndarray
    """(12,) joint position targets [rad], inside the joint-target range."""
    kp: np.ndarray
    """(12,) position gains [N m/rad]."""
    kd: np.ndarray
    """(12,) velocity gains [N m s/rad] (target velocity 0)."""
    action: np.ndarray
    """(13,) the policy's action in [-1, 1]."""
    keyframe: int
    """Index of the key frame being approached after this period (K once the last one is reached)."""
    segment_progress: float
    """Progress in that segment [-] (0 after the last key frame)."""
    pitch: float
    """Unwrapped pitch the observation used [rad] (nose up > 0; a full backward turn reads 2 pi)."""
    observation: np.ndarray
    """The policy's input this period."""


def pitch_angle(quat: np.ndarray) -> float:
    """Angle of the trunk's x axis above the horizon in the world x-z plane, nose up > 0 [rad]
    (backflip.pitch_angle: atan2(R[2, 0], R[0, 0]) of a (w, x, y, z) quaternion)."""
    w, x, y, z = np.asarray(quat, np.float64) / np.linalg.norm(quat)
    return float(np.arctan2(2 * (x * z - w * y), 1 - 2 * (y * y + z * z)))


def unwrap_step(beta_cum: float, beta_now: float) -> float:
    """beta_cum plus the change to beta_now taken in (-pi, pi] (backflip.unwrap_step)."""
    return float(beta_cum + (np.mod(beta_now - beta_cum + np.pi, TWO_PI) - np.pi))


def advance_clock(seg: int, s: float, dt: float, interval: float, num_keys: int) -> tuple[int, float, bool]:
    """One period of the key-frame clock (backflip.advance_clock): (seg, s, reached)."""
    if seg >= num_keys:
        return seg, 0.0, False
    s = s + dt / interval
    if s < 1.0 - _CLOCK_EPS:
        return seg, s, False
    seg += 1
    return seg, (s - 1.0 if seg < num_keys else 0.0), True


class BackflipController(deploy.Controller):
    """The exported backflip policy with its joint history, pitch unwrapping, key-frame clock and bounds.

    Per period: observation (history, gravity, gyro, FK feet, pitch, clock, next nominal pose, last
    action) -> policy -> the next key frame's joint targets (nominal pose + offset, clipped) and the
    segment's interval (nominal x factor) -> the clock advances by the elapsed time / interval ->
    joint targets interpolated from the pose in force at the last key frame. ``reset()`` starts a
    new flip from the standing key frame.
    """

    def __init__(self, spec: dict, onnx_path: str | Path, spec_path: str | Path = deploy.DEPLOY_FILE):
        path = Path(spec_path)
        self.history, self.obs_size, self.action_size = deploy.read_sizes(spec, path)
        poses = deploy.spec_field(spec, "plan.poses", path)
        num_keys = len(poses) if isinstance(poses, list) else 0
        if num_keys < 2:
            raise deploy.DeployFileError(f"{path}: field 'plan.poses' has {num_keys} key frame(s); expected (K, 12) with K >= 2")
        self.poses = deploy.spec_array(spec, "plan.poses", path, (num_keys, 12))
        self.intervals = deploy.spec_array(spec, "plan.intervals", path, (num_keys - 1,), 0.0, lo_open=True)
        self.num_keys = num_keys
        expected = 12 * self.history + 33 + self.num_keys + 1 + 13
        if self.obs_size != expected or self.action_size != 13:
            raise deploy.DeployFileError(f"{path}: observation_size {self.obs_size} / action_size {self.action_size} do not match"
                                  f" the backflip layout with history {self.history} and {self.num_keys} key frames"
                                  f" (expected {expected} / 13)")
        self.joint_range = np.tile(deploy.spec_array(spec, "action.joint_range", path, (3,), 0.0, _MAX_JOINT_OFFSET), 4)
        self.interval_range = deploy.spec_interval(spec, "action.interval_range", path, 0.0, 1.0, lo_open=True)
        deploy.read_common(self, spec, path, Path(onnx_path))
        self.reset()

    def reset(self) -> None:
        """Starts a new flip: key frame 1 next, the standing pose in force, pitch 0, empty history."""
        self.seg, self.s = 1, 0.0
        self.q_from = np.clip(self.poses[0], self.q_lo, self.q_hi)
        self.beta = 0.0
        self.last_action = np.zeros(self.action_size)
        self.last_targets: np.ndarray | None = None
        self.q_hist: np.ndarray | None = None
        self.last_time: float | None = None

    def initial_targets(self) -> np.ndarray:
        """(12,) the standing key frame's pose (the robot stands in it before the first period)."""
        return np.clip(self.poses[0], self.q_lo, self.q_hi)

    def next_nominal(self, seg: int) -> np.ndarray:
        """Nominal pose (12,) of key frame ``seg`` (the last one once all are reached)."""
        return self.poses[min(max(seg, 0), self.num_keys - 1)]

    def clock_features(self) -> np.ndarray:
        """One-hot of the key frame being approached (zeros after the last) and the segment progress."""
        onehot = np.zeros(self.num_keys)
        if self.seg < self.num_keys:
            onehot[self.seg] = 1.0
        return np.concatenate([onehot, [np.clip(self.s, 0.0, 1.0)]])

    def observation(self, r: deploy.Reading) -> np.ndarray:
        """The policy's observation for reading ``r``, checked by :meth:`check_reading` (updates the joint
        history and the unwrapped pitch, replacing them, never changing them in place)."""
        q, gyro, quat = r.q, r.gyro, r.quat
        gravity, _ = deploy.quat_gravity_yaw(quat)
        if self.q_hist is None:
            self.q_hist = np.tile(q, (self.history, 1))
        else:
            self.q_hist = np.concatenate([q[None], self.q_hist[:-1]])
        self.beta = unwrap_step(self.beta, pitch_angle(quat))
        return np.concatenate([
            (self.q_hist - self.nominal_q).reshape(-1), gravity, gyro, self.feet_fk(q).reshape(-1),
            [self.beta / TWO_PI, np.sin(self.beta), np.cos(self.beta)], self.clock_features(),
            self.next_nominal(self.seg) - self.nominal_q, self.last_action,
        ])

    def map_action(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        """Joint offsets (12,) [rad] and the interval factor of an action (13,) (backflip.map_action)."""
        action = np.clip(action, -1.0, 1.0)
        return action[:12] * self.joint_range, float(deploy.unit_interval_map(action[12], self.interval_range, 1.0))

    def step(self, r: deploy.Reading) -> FlipCommand:
        """One control period: reading -> observation -> policy -> key-frame targets and clock -> joint targets.
        A refused reading raises deploy.ControllerFault (send its ``hold``; the next good reading goes on)."""
        elapsed, r, obs, action = self._act(r)
        offsets, factor = self.map_action(action)
        interval = self.intervals[min(max(self.seg - 1, 0), self.num_keys - 2)] * factor
        q_next = np.clip(self.next_nominal(self.seg) + offsets, self.q_lo, self.q_hi)
        in_plan = self.seg < self.num_keys
        seg, s, reached = advance_clock(self.seg, self.s, elapsed, interval, self.num_keys)
        if in_plan:
            q = self.q_from + np.clip(1.0 if reached else s, 0.0, 1.0) * (q_next - self.q_from)
        else:
            q = q_next
        if reached:
            self.q_from = q_next
        self.seg, self.s = seg, s
        self.last_action, self.last_time, self.last_targets = action, r.time, q
        return FlipCommand(q=q, kp=self.kp.copy(), kd=self.kd.copy(), action=action, keyframe=seg, segment_progress=s,
                           pitch=self.beta, observation=obs)
