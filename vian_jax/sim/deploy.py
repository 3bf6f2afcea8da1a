"""The deployed gait controller: NumPy and onnxruntime only (no JAX, no MJX, no MuJoCo).

It loads the file set that training (or ``python -m vian_jax.export RUN_DIR``) writes into a run
folder, ``policy.onnx`` + ``policy_deploy.json``, and turns what the robot's SDK gives every
control period (50 Hz) into joint position targets and PD gains::

    ctrl = Controller.load(run_dir)
    cmd = ctrl.step(Reading(time=t, q=q, dq=dq, quat=quat, gyro=gyro))   # each period
    motors.send(cmd.q, cmd.kp, cmd.kd)

It repeats what vian_jax/tasks/gait/env.py does between two physics steps (docs/env.md, docs/deploy.md):
the observation (joint-position history, gravity direction and gyro from the IMU, heading relative
to the corridor command, FK foot positions, gait phase, last action), the policy, the phase
clock (advanced by the elapsed time and the policy's phase-rate action), the foot targets, the
inverse kinematics (:mod:`vian_jax.sim.legs`, the environment's own definition) and the joint-target
range. ``reset()`` starts a new walk: the next reading becomes the start (phase, history, heading).

A run of another task gets its own controller from the same ``Controller.load(run_dir)``: the
file names its class as "module:Class" (:func:`controller_class`), a subclass of :class:`Controller`
in the task's folder (`vian_jax.tasks.backflip.controller.BackflipController` for task=backflip).
This module reads nothing of the training code, and the shared readers of a deploy file
(:func:`spec_field`, :func:`read_sizes`, :func:`read_drive`) are the task controllers' too.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from vian_jax.sim import legs

DEPLOY_FILE = "policy_deploy.json"  #: written by vian_jax.learn.export.export_deploy
DEPLOY_VERSION = 1
_MAX_STEP_GAP = 5.0  #: a reading later than this many control periods after the last is an error


class DeployFileError(ValueError):
    """A controller file set that cannot be used: the message names the file, the field and what was expected."""


@dataclasses.dataclass
class Reading:
    """What the robot's SDK gives each control period."""

    time: float
    """Robot clock [s] (monotonic)."""
    q: np.ndarray
    """(12,) joint positions, JOINT_NAMES order (FR, FL, RR, RL x abduction, hip, knee) [rad]."""
    dq: np.ndarray
    """(12,) joint velocities [rad/s] (checked, not observed by the policy)."""
    quat: np.ndarray
    """(4,) IMU orientation, world <- trunk, (w, x, y, z)."""
    gyro: np.ndarray
    """(3,) IMU angular velocity in the trunk frame [rad/s]."""
    y_offset: float = 0.0
    """Lateral offset from the start line [m] (odometry or operator; 0 commands the start heading)."""


@dataclasses.dataclass
class Command:
    """What the controller sends to the motors."""

    q: np.ndarray
    """(12,) joint position targets [rad], inside the joint-target range."""
    kp: np.ndarray
    """(12,) position gains [N m/rad]."""
    kd: np.ndarray
    """(12,) velocity gains [N m s/rad] (target velocity 0)."""
    action: np.ndarray
    """(21,) the policy's action in [-1, 1] (for logs)."""
    phase: float
    """Reference phase the targets were taken at [-]."""
    feet: np.ndarray
    """(4, 3) trunk-frame foot targets before the inverse kinematics [m]."""
    observation: np.ndarray
    """The policy's input this period (for logs and checks)."""


# --------------------------------------------------------------------------------------------
# The environment's formulas in NumPy (vian_jax/tasks/gait/env.py, vian_jax/sim/envs/base.py).


def quat_gravity_yaw(quat: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit gravity direction in the trunk frame (-R[2, :]) and yaw [rad] of a (w, x, y, z) quaternion."""
    w, x, y, z = np.asarray(quat, np.float64) / np.linalg.norm(quat)
    gravity = -np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    yaw = float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return gravity, yaw


def unit_interval_map(a: np.ndarray, bounds: tuple[float, float], neutral: float) -> np.ndarray:
    """a in [-1, 1] -> [lo, hi], piecewise linear with 0 -> neutral (vian_jax.sim.envs.base.unit_interval_map)."""
    lo, hi = float(bounds[0]), float(bounds[1])
    a = np.clip(a, -1.0, 1.0)
    return np.where(a >= 0, neutral + a * (hi - neutral), neutral + a * (neutral - lo))


def sample_foot(foot: np.ndarray, phase: float) -> np.ndarray:
    """Reference foot (4, 2) at ``phase`` of a periodic grid (n, 4, 2), linear interpolation (reference.sample)."""
    n = foot.shape[0]
    u = (phase % 1.0) * n
    i0 = int(np.floor(u)) % n
    w = u - np.floor(u)
    return foot[i0] * (1.0 - w) + foot[(i0 + 1) % n] * w


# --------------------------------------------------------------------------------------------
# The controller.


def spec_field(spec: dict, key: str, path: Path, shape: tuple[int, ...] | None = None) -> Any:
    if key not in spec:
        raise DeployFileError(f"{path}: field {key!r} missing; expected a file written by vian_jax.learn.export")
    value = spec[key]
    if shape is not None:
        value = np.asarray(value, np.float64)
        if value.shape != shape:
            raise DeployFileError(f"{path}: field {key!r} has shape {value.shape}, expected {shape}")
    return value


def read_sizes(spec: dict, path: Path) -> tuple[int, int, int]:
    """A deploy file's format version (checked) and its (history, observation_size, action_size)."""
    if spec.get("format_version") != DEPLOY_VERSION:
        raise DeployFileError(f"{path}: format_version {spec.get('format_version')!r}, expected {DEPLOY_VERSION}")
    return (int(spec_field(spec, "history", path)), int(spec_field(spec, "observation_size", path)),
            int(spec_field(spec, "action_size", path)))


def read_drive(ctrl, spec: dict, path: Path, onnx_path: str | Path) -> None:
    """Sets the fields both controllers drive the robot with: joint target bounds (q_lo, q_hi), PD
    gains (kp, kd), torque_limit, and the ONNX session with its input name."""
    import onnxruntime

    rng = spec_field(spec, "joint_target_range", path, (12, 2))
    ctrl.q_lo, ctrl.q_hi = rng[:, 0], rng[:, 1]
    ctrl.kp = spec_field(spec, "kp", path, (12,))
    ctrl.kd = spec_field(spec, "kd", path, (12,))
    ctrl.torque_limit = spec_field(spec, "torque_limit", path, (12,))
    ctrl.session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    ctrl.input_name = spec["onnx"]["input"]


class Controller:
    """The exported gait policy with its observation history, phase clock, IK and bounds."""

    def __init__(self, spec: dict, onnx_path: str | Path, spec_path: str | Path = DEPLOY_FILE):
        path = Path(spec_path)
        self.history, self.obs_size, self.action_size = read_sizes(spec, path)
        if self.obs_size != 12 * self.history + 43 or self.action_size != 21:
            raise DeployFileError(f"{path}: observation_size {self.obs_size} / action_size {self.action_size} do not"
                                  f" match the gait layout with history {self.history} (expected {12 * self.history + 43} / 21)")
        self.dt = float(spec_field(spec, "control_dt_s", path))
        self.init_phase = float(spec_field(spec, "init_phase", path))
        action = spec_field(spec, "action", path)
        self.scale_range = tuple(action["scale_range"])
        self.offset_max = np.asarray(action["offset_max"], np.float64)
        self.rate_range = tuple(action["rate_range"])
        steering = spec_field(spec, "steering", path)
        self.steer_gain, self.max_heading = float(steering["gain"]), float(steering["max_heading"])
        ref = spec_field(spec, "reference", path)
        self.foot_ref = np.asarray(ref["foot"], np.float64)
        self.period = float(ref["period_s"])
        self.cycles = int(ref.get("cycles", 1))
        if self.foot_ref.ndim != 3 or self.foot_ref.shape[1:] != (4, 2) or not ref.get("periodic", False):
            raise DeployFileError(f"{path}: field 'reference' must be periodic with foot (n, 4, 2), got {self.foot_ref.shape}")
        self.nominal_q = spec_field(spec, "nominal_joints", path, (12,))
        self.nominal_feet = spec_field(spec, "nominal_feet", path, (4, 3))
        self.geometry = legs.LegGeometry.from_json(spec_field(spec, "legs", path))
        read_drive(self, spec, path, onnx_path)
        self.reset()

    @classmethod
    def load(cls, run_dir: str | Path) -> "Controller":
        """The controller of a run folder (its policy_deploy.json and policy.onnx): the class the file
        names in its field ``controller`` (written from the task's ``Task.deploy_controller``): this
        :class:`Controller` for a gait run, a task's own subclass (in its folder's ``controller.py``,
        e.g. `vian_jax.tasks.backflip.controller.BackflipController`) for another."""
        run_dir = Path(run_dir)
        spec_path = run_dir / DEPLOY_FILE
        if not spec_path.exists():
            raise FileNotFoundError(f"{spec_path}: no controller file set; write it with python -m vian_jax.export {run_dir}")
        try:
            spec = json.loads(spec_path.read_text())
        except json.JSONDecodeError as err:
            raise DeployFileError(f"{spec_path}: not JSON ({err})") from None
        onnx_path = run_dir / spec_field(spec, "onnx", spec_path)["file"]
        if not onnx_path.exists():
            raise FileNotFoundError(f"{onnx_path}: the policy named by {spec_path} is missing")
        if "controller" not in spec:
            raise DeployFileError(f"{spec_path}: no field 'controller' (a file written by an older version of vian_jax);"
                                  f" write it again with python -m vian_jax.export {run_dir}")
        return controller_class(spec["controller"], spec_path)(spec, onnx_path, spec_path)

    # ---- state -----------------------------------------------------------------------------

    def reset(self) -> None:
        """Starts a new walk: the next reading fills the history and sets the start heading."""
        self.phase = self.init_phase
        self.last_action = np.zeros(self.action_size)
        self.q_hist: np.ndarray | None = None
        self.last_time: float | None = None
        self.yaw0 = 0.0

    def initial_targets(self) -> np.ndarray:
        """(12,) joint targets the robot stands in before the first period (the zero action at the initial phase)."""
        return self.targets(np.zeros(self.action_size), self.init_phase)[0]

    def policy(self, obs: np.ndarray) -> np.ndarray:
        """The ONNX policy: observation (..., obs_size) -> action (..., action_size) in [-1, 1]."""
        obs = np.asarray(obs, np.float32)
        batch = obs.reshape(-1, obs.shape[-1])
        out = self.session.run(None, {self.input_name: batch})[0]
        return out.reshape(*obs.shape[:-1], out.shape[-1])

    def feet_fk(self, q: np.ndarray) -> np.ndarray:
        """Foot-centre positions (4, 3) in the trunk frame of joint angles (12,)."""
        return legs.feet_fk(np.asarray(q, np.float64), self.geometry, np)

    def heading(self, yaw: float, y_offset: float) -> float:
        """Yaw from the start minus the corridor command, wrapped to [-pi, pi) (gait.heading_error)."""
        command = np.clip(-self.steer_gain * y_offset, -self.max_heading, self.max_heading)
        return float(np.mod(yaw - self.yaw0 - command + np.pi, 2.0 * np.pi) - np.pi)

    def observation(self, r: Reading) -> np.ndarray:
        """The policy's observation for reading ``r`` (updates the joint history; the first reading fills it)."""
        q = self._checked(r.q, (12,), "q")
        self._checked(r.dq, (12,), "dq")
        gyro = self._checked(r.gyro, (3,), "gyro")
        gravity, yaw = quat_gravity_yaw(self._checked(r.quat, (4,), "quat"))
        if self.q_hist is None:
            self.q_hist = np.tile(q, (self.history, 1))
            self.yaw0 = yaw
        else:
            self.q_hist = np.concatenate([q[None], self.q_hist[:-1]])
        heading = self.heading(yaw, float(r.y_offset))
        two_pi_phase = 2.0 * np.pi * np.mod(self.phase * self.cycles, 1.0)  # the gait phase (reference.gait_phase)
        return np.concatenate([
            (self.q_hist - self.nominal_q).reshape(-1), gravity, [np.sin(heading), np.cos(heading)], gyro,
            self.feet_fk(q).reshape(-1), [np.sin(two_pi_phase), np.cos(two_pi_phase)], self.last_action,
        ])

    def targets(self, action: np.ndarray, phase: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint targets (12,) in range and trunk-frame foot targets (4, 3) of ``action`` at ``phase``."""
        scale = unit_interval_map(action[0:8], self.scale_range, 1.0).reshape(4, 2)
        offset = np.clip(action[8:20], -1.0, 1.0).reshape(4, 3) * self.offset_max
        ref = sample_foot(self.foot_ref, phase)
        shaped = np.stack([scale[:, 0] * ref[:, 0], np.zeros(4), scale[:, 1] * ref[:, 1]], axis=-1)
        feet = self.nominal_feet + shaped + offset
        q, _ = legs.feet_ik(feet, self.geometry, np)
        return np.clip(q, self.q_lo, self.q_hi), feet

    def _act(self, r: Reading) -> tuple[float, np.ndarray, np.ndarray]:
        """The time since the last reading (checked), the observation and the policy's action in [-1, 1]
        (non-finite entries as 0): the start of every controller's step."""
        elapsed = self.dt if self.last_time is None else float(r.time) - self.last_time
        if not 0.0 < elapsed <= _MAX_STEP_GAP * self.dt:
            raise ValueError(f"Reading.time: {r.time} is {elapsed:.4f} s after the last reading; expected (0,"
                             f" {_MAX_STEP_GAP * self.dt}] s (call reset() after a pause)")
        obs = self.observation(r)
        action = self.policy(obs)
        action = np.clip(np.where(np.isfinite(action), action, 0.0), -1.0, 1.0).astype(np.float64)
        return elapsed, obs, action

    def step(self, r: Reading) -> Command:
        """One control period: reading -> observation -> policy -> phase clock -> foot and joint targets."""
        elapsed, obs, action = self._act(r)
        rate = float(unit_interval_map(action[20], self.rate_range, 0.0))
        self.phase = float(np.mod(self.phase + elapsed / self.period * (1.0 + rate), 1.0))
        q, feet = self.targets(action, self.phase)
        self.last_action, self.last_time = action, float(r.time)
        return Command(q=q, kp=self.kp.copy(), kd=self.kd.copy(), action=action, phase=self.phase, feet=feet, observation=obs)

    @staticmethod
    def _checked(x: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
        x = np.asarray(x, np.float64)
        if x.shape != shape:
            raise ValueError(f"Reading.{name}: expected shape {shape}, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"Reading.{name}: non-finite values {x.tolist()}")
        return x


def controller_class(name: str, spec_path: str | Path = DEPLOY_FILE) -> type[Controller]:
    """The controller class a deploy file names in its field ``controller``: ``"module:Class"``, a
    module of vian_jax (this one for the gaits' :class:`Controller`, a task folder's ``controller.py``
    for a task's own) and a subclass of :class:`Controller` in it. The module is imported by that
    name: no table here lists the tasks, and a task's controller module, like this one, imports
    neither JAX nor MuJoCo. A DeployFileError names the file, the field and what was expected."""
    import importlib

    module_name, sep, class_name = str(name).partition(":")
    expected = "'vian_jax.<module>:<Class>', a Controller class (Task.deploy_controller)"
    if not sep or not module_name.startswith("vian_jax.") or not class_name.isidentifier():
        raise DeployFileError(f"{spec_path}: field 'controller' is {name!r}; expected {expected}; a file written by an"
                              " older version of vian_jax names a bare class: write it again with python -m vian_jax.export")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise DeployFileError(f"{spec_path}: field 'controller' is {name!r}: cannot import {module_name} ({err})") from None
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise DeployFileError(f"{spec_path}: field 'controller' is {name!r}: {module_name} has no Controller class"
                              f" {class_name!r}; expected {expected}")
    return cls

