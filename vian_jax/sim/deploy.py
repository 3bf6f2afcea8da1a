"""The deployed gait controller: NumPy and onnxruntime only (no JAX, no MJX, no MuJoCo).

It loads the file set that training (or ``python -m vian_jax.export RUN_DIR``) writes into a run
folder, ``policy.onnx`` + ``policy_deploy.json``, and turns what the robot's SDK gives every
control period (50 Hz) into joint position targets and PD gains::

    ctrl = Controller.load(run_dir)          # DeployFileError: a field it cannot run with
    try:                                     # each period
        cmd = ctrl.step(Reading(time=t, q=q, dq=dq, quat=quat, gyro=gyro))
    except ControllerFault as fault:         # a reading it refuses: the fault mode's Hold
        cmd = fault.hold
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
(:func:`spec_field` and its checked forms, :func:`read_sizes`, :func:`read_common`) are the task
controllers' too, and so are the checks of each reading (:meth:`Controller.check_reading`) and the
fault mode (:class:`ControllerFault`, :class:`Hold`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from vian_jax.sim import legs

DEPLOY_FILE = "policy_deploy.json"  #: written by vian_jax.learn.export.export_deploy
DEPLOY_VERSION = 1
#: The legs and the 12 joints in Reading.q's order (those of vian_jax.sim.robot.constants, which loads MuJoCo).
LEG_NAMES: tuple[str, ...] = ("FR", "FL", "RR", "RL")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{k}_joint" for leg in LEG_NAMES for k in ("hip", "thigh", "calf"))
LEG_SIDES = (-1, 1, -1, 1)  #: -1 right, +1 left (legs.LegGeometry.leg_sides)
#: The gait observation's parts in order (written by vian_jax.tasks.gait.record.deploy_spec; Controller.observation).
GAIT_OBSERVATION_LAYOUT: tuple[str, ...] = (
    "joint_pos_history - nominal (newest first)", "gravity_trunk", "sin_cos_heading_error", "gyro_trunk", "feet_fk_trunk",
    "sin_cos_2pi_phase", "last_action")

# What a deploy file may hold (docs/deploy.md, "What the controller refuses").
_MAX_CONTROL_DT = 0.1  #: control period [s]
_MAX_LINK_M = 1.0  #: hip offsets and link lengths [m] (the A1's: 0.183, 0.085, 0.2)
_MAX_FOOT_M = 0.4  #: reference foot excursions and action offsets [m] (the A1's leg is 0.4 m long)
_MAX_KP, _MAX_KD, _MAX_TORQUE = 1000.0, 100.0, 100.0  #: [N m/rad], [N m s/rad], [N m] (the A1's: 100, 1-2, 33.5)
_LIMIT_TOL = 1e-6  #: [rad] joint-target range beyond the joint limits (float round-off)
_FEET_TOL = 1e-3  #: [m] nominal feet against the FK of the nominal joints
_MIN_CYCLE_PERIODS = 2  #: control periods per gait cycle, at least

# What a reading may hold; the controller refuses anything else (ControllerFault).
_MAX_STEP_GAP = 5.0  #: a reading later than this many control periods after the last is refused
_JOINT_SLACK = 0.2  #: [rad] a joint reading beyond its limits by more than this is beyond the joint's reach
_MAX_JOINT_SPEED = 100.0  #: [rad/s] |dq| (about 5 x the A1 motor's 21 rad/s)
_MAX_GYRO = 100.0  #: [rad/s] |gyro| (a full turn in 63 ms; MEMS IMUs saturate near 35)
_QUAT_TOL = 0.01  #: | |quat| - 1 | of a unit quaternion


class DeployFileError(ValueError):
    """A controller file set that cannot be used: the message names the file, the field and what was expected."""


@dataclasses.dataclass
class Hold:
    """The fault mode: what the robot is sent while the controller refuses a reading (docs/deploy.md)."""

    q: np.ndarray
    """(12,) joint targets [rad]: those last sent (before the first period, the standing targets)."""
    kp: np.ndarray
    """(12,) position gains [N m/rad], the run's."""
    kd: np.ndarray
    """(12,) velocity gains [N m s/rad], the run's (target velocity 0)."""


class ControllerFault(ValueError):
    """A reading (or the policy's action for it) that the controller refused: the message names the field
    and what was expected; ``hold`` is what to send the motors instead. The controller is left as it
    was before the reading."""

    def __init__(self, message: str, hold: Hold | None = None):
        super().__init__(message)
        self.hold = hold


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
# Reading a deploy file: every field checked, one DeployFileError naming the file and the field.


def _show(x: Any) -> str:
    """A value for a message (arrays of more than 24 numbers by their shape)."""
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, np.ndarray):
        return f"an array of shape {x.shape}" if x.size > 24 else str([float(f"{v:.6g}") for v in x.ravel()])
    text = repr(x)
    return text if len(text) <= 120 else text[:117] + "..."


def _bounds(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    """'in (0, 0.1]', '>= 0', '> 0' or '' (no bounds)."""
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {hi:g}"
    return ""


def _inside(x: np.ndarray, lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> np.ndarray:
    """Where x lies inside the bounds (a boolean array of x's shape)."""
    ok = np.ones(np.shape(x), bool)
    if lo is not None:
        ok &= (x > lo) if lo_open else (x >= lo)
    if hi is not None:
        ok &= (x < hi) if hi_open else (x <= hi)
    return ok


def spec_field(spec: dict, key: str, path: Path, shape: tuple[int, ...] | None = None) -> Any:
    """Field ``key`` of a deploy file (a dotted name reads into its objects: ``"reference.period_s"``);
    with ``shape``, as a float64 array of that shape. A DeployFileError names the file and the field."""
    value: Any = spec
    parts = key.split(".")
    for i, part in enumerate(parts):
        if not isinstance(value, dict):
            where = ".".join(parts[:i])
            raise DeployFileError(f"{path}: field {where!r} is {_show(value)}; expected an object holding {part!r}")
        if part not in value:
            raise DeployFileError(f"{path}: field {key!r} missing; expected a file written by vian_jax.learn.export")
        value = value[part]
    if shape is None:
        return value
    try:
        array = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise DeployFileError(f"{path}: field {key!r} is {_show(value)}; expected numbers of shape {shape}") from None
    if array.shape != shape:
        raise DeployFileError(f"{path}: field {key!r} has shape {array.shape}, expected numbers of shape {shape}")
    return array


def spec_text(spec: dict, key: str, path: Path) -> str:
    """A field that must be a non-empty string."""
    value = spec_field(spec, key, path)
    if not isinstance(value, str) or not value:
        raise DeployFileError(f"{path}: field {key!r} is {_show(value)}; expected a non-empty string")
    return value


def spec_number(spec: dict, key: str, path: Path, lo: float | None = None, hi: float | None = None, *,
                lo_open: bool = False, hi_open: bool = False) -> float:
    """A field that must be one finite number, inside the bounds given (open or closed)."""
    value = spec_field(spec, key, path)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not (ok and _inside(np.float64(value), lo, hi, lo_open, hi_open)):
        raise DeployFileError(f"{path}: field {key!r} is {_show(value)}; expected a finite number{_bounds(lo, hi, lo_open, hi_open)}")
    return float(value)


def spec_whole(spec: dict, key: str, path: Path, lo: int = 1) -> int:
    """A field that must be a whole number >= ``lo``."""
    value = spec_field(spec, key, path)
    whole = isinstance(value, int) and not isinstance(value, bool) or isinstance(value, float) and value.is_integer()
    if not whole or value < lo:
        raise DeployFileError(f"{path}: field {key!r} is {_show(value)}; expected a whole number >= {lo}")
    return int(value)


def spec_array(spec: dict, key: str, path: Path, shape: tuple[int, ...], lo: float | None = None, hi: float | None = None,
               *, lo_open: bool = False, hi_open: bool = False) -> np.ndarray:
    """A field that must be finite numbers of ``shape``, every one inside the bounds given."""
    value = spec_field(spec, key, path, shape)
    if not np.all(np.isfinite(value)):
        raise DeployFileError(f"{path}: field {key!r} has non-finite values {_show(value)}; expected finite numbers")
    inside = _inside(value, lo, hi, lo_open, hi_open)
    if not np.all(inside):
        bad = np.argwhere(~inside)[0]
        where = "" if value.size <= 24 else f" ({value[tuple(bad)]:.6g} at index {bad.tolist()})"
        raise DeployFileError(f"{path}: field {key!r} is {_show(value)}{where}; expected every value{_bounds(lo, hi, lo_open, hi_open)}")
    return value


def spec_interval(spec: dict, key: str, path: Path, lo: float | None, inner: float, hi: float | None = None, *,
                  lo_open: bool = False) -> tuple[float, float]:
    """A field [low, high] of finite numbers with lo <= low <= inner <= high (<= hi): what
    :func:`unit_interval_map` maps [-1, 0, 1] onto."""
    low, high = spec_array(spec, key, path, (2,))
    ok = low <= inner <= high and (lo is None or (low > lo if lo_open else low >= lo)) and (hi is None or high <= hi)
    if not ok:
        first = "" if lo is None else f"{lo:g} {'<' if lo_open else '<='} "
        last = "" if hi is None else f" <= {hi:g}"
        raise DeployFileError(f"{path}: field {key!r} is {_show(np.array([low, high]))}; expected [low, high] with"
                              f" {first}low <= {inner:g} <= high{last}")
    return float(low), float(high)


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, as 64 lowercase hex digits (a deploy file's ``onnx.sha256``)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_sizes(spec: dict, path: Path) -> tuple[int, int, int]:
    """A deploy file's format version (checked) and its (history, observation_size, action_size)."""
    if spec.get("format_version") != DEPLOY_VERSION:
        raise DeployFileError(f"{path}: format_version {spec.get('format_version')!r}, expected {DEPLOY_VERSION}")
    return spec_whole(spec, "history", path), spec_whole(spec, "observation_size", path), spec_whole(spec, "action_size", path)


def read_legs(spec: dict, path: Path) -> legs.LegGeometry:
    """The leg geometry (field ``legs``), checked: the hips where the A1's are (front legs ahead of the
    trunk origin, left legs on its left), the sides (-1, 1, -1, 1), positive lengths of at most
    _MAX_LINK_M and joint limits with each lower limit below its upper one."""
    if not isinstance(spec_field(spec, "legs", path), dict):
        raise DeployFileError(f"{path}: field 'legs' is {_show(spec['legs'])}; expected an object holding 'hip_offsets',"
                              " 'leg_sides', 'hip_length', 'l_thigh', 'l_calf', 'joint_lower', 'joint_upper'")
    hips = spec_array(spec, "legs.hip_offsets", path, (4, 3), -_MAX_LINK_M, _MAX_LINK_M)
    if not (np.all(np.sign(hips[:, 0]) == [1, 1, -1, -1]) and np.all(np.sign(hips[:, 1]) == [-1, 1, -1, 1])):
        raise DeployFileError(f"{path}: field 'legs.hip_offsets' is {_show(hips)}; expected the hips of legs {list(LEG_NAMES)}:"
                              " x > 0 for the front legs, < 0 for the rear, y > 0 for the left legs, < 0 for the right")
    sides = spec_array(spec, "legs.leg_sides", path, (4,))
    if not np.array_equal(sides, LEG_SIDES):
        raise DeployFileError(f"{path}: field 'legs.leg_sides' is {_show(sides)}; expected {list(LEG_SIDES)} (legs {list(LEG_NAMES)})")
    lengths = {k: spec_number(spec, f"legs.{k}", path, 0.0, _MAX_LINK_M, lo_open=True) for k in ("hip_length", "l_thigh", "l_calf")}
    lower = spec_array(spec, "legs.joint_lower", path, (3,), -2 * np.pi, 2 * np.pi)
    upper = spec_array(spec, "legs.joint_upper", path, (3,), -2 * np.pi, 2 * np.pi)
    if not np.all(lower < upper):
        raise DeployFileError(f"{path}: fields 'legs.joint_lower' and 'legs.joint_upper' are {_show(lower)} and {_show(upper)};"
                              " expected each lower limit below its upper limit (abduction, hip, knee)")
    return legs.LegGeometry(hip_offsets=hips, leg_sides=sides, joint_lower=lower, joint_upper=upper, **lengths)


def read_common(ctrl: "Controller", spec: dict, path: Path, onnx_path: Path) -> None:
    """Reads and checks the fields every task's deploy file holds besides its sizes, and sets them on
    ``ctrl``: the run's labels, ``dt`` (control_dt_s), ``geometry`` (legs), the joint-target bounds
    (``q_lo``, ``q_hi``: inside the legs' joint limits), ``nominal_q`` (inside them), the PD gains
    ``kp`` and ``kd`` and ``torque_limit``, and the policy (:func:`read_policy`). ``ctrl.obs_size`` and
    ``ctrl.action_size`` must be set (:func:`read_sizes`)."""
    for key in ("task", "clip", "variant", "mujoco_version"):
        spec_text(spec, key, path)
    ctrl.dt = spec_number(spec, "control_dt_s", path, 0.0, _MAX_CONTROL_DT, lo_open=True)
    names = spec_field(spec, "joint_names", path)
    if names != list(JOINT_NAMES):
        raise DeployFileError(f"{path}: field 'joint_names' is {_show(names)}; expected {list(JOINT_NAMES)} (the order of Reading.q)")
    ctrl.geometry = read_legs(spec, path)
    lower, upper = np.tile(ctrl.geometry.joint_lower, 4), np.tile(ctrl.geometry.joint_upper, 4)
    rng = spec_array(spec, "joint_target_range", path, (12, 2))
    for j, (lo, hi) in enumerate(rng):
        if not (lower[j] - _LIMIT_TOL <= lo < hi <= upper[j] + _LIMIT_TOL):
            raise DeployFileError(f"{path}: field 'joint_target_range' row {j} ({JOINT_NAMES[j]}) is {_show(rng[j])}; expected"
                                  f" [low, high] per joint with low < high inside the joint's limits [{lower[j]:.6g}, {upper[j]:.6g}]"
                                  " ('legs.joint_lower', 'legs.joint_upper')")
    ctrl.q_lo, ctrl.q_hi = rng[:, 0], rng[:, 1]
    ctrl.nominal_q = spec_array(spec, "nominal_joints", path, (12,))
    outside = np.flatnonzero((ctrl.nominal_q < ctrl.q_lo) | (ctrl.nominal_q > ctrl.q_hi))
    if outside.size:
        raise DeployFileError(f"{path}: field 'nominal_joints' is {_show(ctrl.nominal_q)}; expected a pose inside"
                              f" 'joint_target_range' ({', '.join(JOINT_NAMES[j] for j in outside)} outside)")
    ctrl.kp = spec_array(spec, "kp", path, (12,), 0.0, _MAX_KP, lo_open=True)
    ctrl.kd = spec_array(spec, "kd", path, (12,), 0.0, _MAX_KD)
    ctrl.torque_limit = spec_array(spec, "torque_limit", path, (12,), 0.0, _MAX_TORQUE, lo_open=True)
    read_policy(ctrl, spec, path, onnx_path)


def read_policy(ctrl: "Controller", spec: dict, path: Path, onnx_path: Path) -> None:
    """The ONNX policy (fields ``onnx.*``), checked before it drives anything: the file is not empty,
    matches the SHA-256 the deploy file records (``onnx.sha256``, where it records one), loads in
    onnxruntime, has one input ``onnx.input`` (batch, observation_size) and an output ``onnx.output``
    (batch, action_size), and gives a finite action for a zero observation. Sets ``ctrl.session``,
    ``input_name``, ``output_name`` and ``onnx_path``. A damaged file is one DeployFileError naming it."""
    import onnxruntime

    again = "write it again with python -m vian_jax.export RUN_DIR"
    ctrl.input_name, ctrl.output_name = spec_text(spec, "onnx.input", path), spec_text(spec, "onnx.output", path)
    spec_text(spec, "onnx.normalization", path)
    ctrl.onnx_path = onnx_path = Path(onnx_path)
    size = onnx_path.stat().st_size
    if size == 0:
        raise DeployFileError(f"{onnx_path}: empty file (0 bytes); {again}")
    recorded = spec["onnx"].get("sha256")
    if recorded is not None:
        if not (isinstance(recorded, str) and re.fullmatch(r"[0-9a-f]{64}", recorded)):
            raise DeployFileError(f"{path}: field 'onnx.sha256' is {_show(recorded)}; expected 64 lowercase hex digits")
        digest = file_sha256(onnx_path)
        if digest != recorded:
            raise DeployFileError(f"{onnx_path}: SHA-256 {digest} differs from the {recorded} that {path} records"
                                  f" (a changed or damaged policy); {again}")
    try:
        ctrl.session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime's own exception classes, with C++ file paths in their text
        raise DeployFileError(f"{onnx_path}: not a loadable ONNX model ({size} bytes; onnxruntime:"
                              f" {type(err).__name__}); {again}") from None
    inputs = [(x.name, list(x.shape)) for x in ctrl.session.get_inputs()]
    outputs = [(x.name, list(x.shape)) for x in ctrl.session.get_outputs()]
    if len(inputs) != 1 or inputs[0][0] != ctrl.input_name or inputs[0][1][-1:] != [ctrl.obs_size]:
        raise DeployFileError(f"{path}: field 'onnx.input' is {ctrl.input_name!r} and 'observation_size' {ctrl.obs_size};"
                              f" {onnx_path} has inputs {inputs}; expected one input {ctrl.input_name!r} (batch, {ctrl.obs_size})")
    if dict(outputs).get(ctrl.output_name, [])[-1:] != [ctrl.action_size]:
        raise DeployFileError(f"{path}: field 'onnx.output' is {ctrl.output_name!r} and 'action_size' {ctrl.action_size};"
                              f" {onnx_path} has outputs {outputs}; expected an output {ctrl.output_name!r} (batch, {ctrl.action_size})")
    action = ctrl.policy(np.zeros(ctrl.obs_size))
    if not np.all(np.isfinite(action)):
        raise DeployFileError(f"{onnx_path}: the policy's action for a zero observation is {_show(np.asarray(action, np.float64))};"
                              f" expected finite values (non-finite weights?); {again}")


def read_gait(ctrl: "Controller", spec: dict, path: Path) -> None:
    """The gait's own fields (vian_jax.tasks.gait.record.deploy_spec), checked and set on ``ctrl``:
    the observation layout, the initial phase, the action mapping, the steering, the reference (a
    periodic foot trajectory whose gait cycle spans at least _MIN_CYCLE_PERIODS control periods) and
    the nominal feet (the FK of the nominal joints)."""
    layout = spec_field(spec, "observation_layout", path)
    if layout != list(GAIT_OBSERVATION_LAYOUT):
        raise DeployFileError(f"{path}: field 'observation_layout' is {_show(layout)}; expected {list(GAIT_OBSERVATION_LAYOUT)}")
    ctrl.init_phase = spec_number(spec, "init_phase", path, 0.0, 1.0, hi_open=True)
    ctrl.scale_range = spec_interval(spec, "action.scale_range", path, 0.0, 1.0)
    ctrl.offset_max = spec_array(spec, "action.offset_max", path, (3,), 0.0, _MAX_FOOT_M)
    ctrl.rate_range = spec_interval(spec, "action.rate_range", path, -1.0, 0.0, lo_open=True)
    ctrl.steer_gain = spec_number(spec, "steering.gain", path, 0.0)
    ctrl.max_heading = spec_number(spec, "steering.max_heading", path, 0.0, np.pi / 2, lo_open=True, hi_open=True)
    foot = spec_field(spec, "reference.foot", path)
    n = len(foot) if isinstance(foot, list) else 0
    if n < 2:
        raise DeployFileError(f"{path}: field 'reference.foot' has {n} sample(s); expected (n, 4, 2) with n >= 2")
    ctrl.foot_ref = spec_array(spec, "reference.foot", path, (n, 4, 2), -_MAX_FOOT_M, _MAX_FOOT_M)
    ctrl.cycles = spec_whole(spec, "reference.cycles", path)
    ctrl.period = spec_number(spec, "reference.period_s", path, 0.0, lo_open=True)
    if ctrl.period / ctrl.cycles < _MIN_CYCLE_PERIODS * ctrl.dt:
        raise DeployFileError(f"{path}: field 'reference.period_s' is {ctrl.period:g} s for {ctrl.cycles} cycle(s); expected"
                              f" at least {_MIN_CYCLE_PERIODS} control periods ({_MIN_CYCLE_PERIODS * ctrl.dt:g} s) per cycle")
    if spec_field(spec, "reference.periodic", path) is not True:
        raise DeployFileError(f"{path}: field 'reference.periodic' is {_show(spec['reference']['periodic'])}; expected true")
    order = spec_field(spec, "foot_order", path)
    if order != list(LEG_NAMES):
        raise DeployFileError(f"{path}: field 'foot_order' is {_show(order)}; expected {list(LEG_NAMES)}")
    ctrl.nominal_feet = spec_array(spec, "nominal_feet", path, (4, 3))
    fk = legs.feet_fk(ctrl.nominal_q, ctrl.geometry, np)
    if np.abs(fk - ctrl.nominal_feet).max() > _FEET_TOL:
        raise DeployFileError(f"{path}: field 'nominal_feet' is {_show(ctrl.nominal_feet)}; expected the feet of 'nominal_joints'"
                              f" {_show(np.round(fk, 4))} (to {_FEET_TOL:g} m)")


# --------------------------------------------------------------------------------------------
# The controller.


class Controller:
    """The exported gait policy with its observation history, phase clock, IK and bounds.

    Every field of the deploy file is checked when it is read (:func:`read_sizes`, :func:`read_common`,
    :func:`read_gait`), every reading and the policy's action for it on each step (:meth:`check_reading`):
    a refused reading raises :class:`ControllerFault`, whose ``hold`` is what to send instead.
    """

    def __init__(self, spec: dict, onnx_path: str | Path, spec_path: str | Path = DEPLOY_FILE):
        path = Path(spec_path)
        self.history, self.obs_size, self.action_size = read_sizes(spec, path)
        if self.obs_size != 12 * self.history + 43 or self.action_size != 21:
            raise DeployFileError(f"{path}: observation_size {self.obs_size} / action_size {self.action_size} do not"
                                  f" match the gait layout with history {self.history} (expected {12 * self.history + 43} / 21)")
        read_common(self, spec, path, Path(onnx_path))
        read_gait(self, spec, path)
        self.reset()

    @classmethod
    def load(cls, run_dir: str | Path) -> "Controller":
        """The controller of a run folder (its policy_deploy.json and policy.onnx): the class the file
        names in its field ``controller`` (written from the task's ``Task.deploy_controller``): this
        :class:`Controller` for a gait run, a task's own subclass (in its folder's ``controller.py``,
        e.g. `vian_jax.tasks.backflip.controller.BackflipController`) for another. The policy must lie
        in the run folder; a field the controller cannot run with is a DeployFileError naming it."""
        run_dir = Path(run_dir)
        spec_path = run_dir / DEPLOY_FILE
        if not spec_path.exists():
            raise FileNotFoundError(f"{spec_path}: no controller file set; write it with python -m vian_jax.export {run_dir}")
        try:
            spec = json.loads(spec_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise DeployFileError(f"{spec_path}: not JSON ({err})") from None
        if not isinstance(spec, dict):
            raise DeployFileError(f"{spec_path}: a JSON {type(spec).__name__}; expected an object (a file written by vian_jax.learn.export)")
        name = spec_field(spec, "onnx.file", spec_path)
        if not isinstance(name, str) or not name:
            raise DeployFileError(f"{spec_path}: field 'onnx.file' is {_show(name)}; expected a file name in the run folder")
        onnx_path = run_dir / name
        if run_dir.resolve() not in onnx_path.resolve().parents:
            raise DeployFileError(f"{spec_path}: field 'onnx.file' is {name!r}, which lies outside the run folder {run_dir};"
                                  " expected a file in it (policy.onnx)")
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
        self.last_targets: np.ndarray | None = None
        self.q_hist: np.ndarray | None = None
        self.last_time: float | None = None
        self.yaw0 = 0.0

    def initial_targets(self) -> np.ndarray:
        """(12,) joint targets the robot stands in before the first period (the zero action at the initial phase)."""
        return self.targets(np.zeros(self.action_size), self.init_phase)[0]

    def hold(self) -> Hold:
        """The fault mode's command: the joint targets last sent (the standing targets before the
        first period after :meth:`reset`) with the run's gains."""
        q = self.initial_targets() if self.last_targets is None else self.last_targets
        return Hold(q=np.array(q), kp=self.kp.copy(), kd=self.kd.copy())

    def policy(self, obs: np.ndarray) -> np.ndarray:
        """The ONNX policy: observation (..., obs_size) -> action (..., action_size) in [-1, 1]."""
        obs = np.asarray(obs, np.float32)
        batch = obs.reshape(-1, obs.shape[-1])
        out = self.session.run([self.output_name], {self.input_name: batch})[0]
        return out.reshape(*obs.shape[:-1], out.shape[-1])

    def feet_fk(self, q: np.ndarray) -> np.ndarray:
        """Foot-centre positions (4, 3) in the trunk frame of joint angles (12,)."""
        return legs.feet_fk(np.asarray(q, np.float64), self.geometry, np)

    def heading(self, yaw: float, y_offset: float) -> float:
        """Yaw from the start minus the corridor command, wrapped to [-pi, pi) (gait.heading_error)."""
        command = np.clip(-self.steer_gain * y_offset, -self.max_heading, self.max_heading)
        return float(np.mod(yaw - self.yaw0 - command + np.pi, 2.0 * np.pi) - np.pi)

    def check_reading(self, r: Reading) -> Reading:
        """The reading with float64 arrays, each field checked: ``time`` finite and at most 5 control
        periods after the last reading; ``q`` within the joints' reach (their limits +- _JOINT_SLACK);
        ``dq`` and ``gyro`` finite and below _MAX_JOINT_SPEED / _MAX_GYRO; ``quat`` a unit quaternion
        (to _QUAT_TOL); ``y_offset`` finite. A refused field raises ControllerFault (without its hold)."""
        time = _reading_number(r.time, "time")
        elapsed = self.dt if self.last_time is None else time - self.last_time
        if not 0.0 < elapsed <= _MAX_STEP_GAP * self.dt:
            raise ControllerFault(f"Reading.time: {time:g} is {elapsed:.4f} s after the last reading; expected (0,"
                                  f" {_MAX_STEP_GAP * self.dt:g}] s (call reset() after a pause)")
        q = _reading_array(r.q, (12,), "q")
        lower = np.tile(self.geometry.joint_lower, 4) - _JOINT_SLACK
        upper = np.tile(self.geometry.joint_upper, 4) + _JOINT_SLACK
        beyond = np.flatnonzero((q < lower) | (q > upper))
        if beyond.size:
            j = int(beyond[0])
            raise ControllerFault(f"Reading.q: {JOINT_NAMES[j]} at {q[j]:.6g} rad lies beyond the joint's reach; expected"
                                  f" [{lower[j]:.4f}, {upper[j]:.4f}] rad (its limits +- {_JOINT_SLACK:g})"
                                  + (f"; {beyond.size - 1} more joint(s) beyond theirs" if beyond.size > 1 else ""))
        dq = _reading_array(r.dq, (12,), "dq", _MAX_JOINT_SPEED)
        gyro = _reading_array(r.gyro, (3,), "gyro", _MAX_GYRO)
        quat = _reading_array(r.quat, (4,), "quat")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > _QUAT_TOL:
            raise ControllerFault(f"Reading.quat: {_show(quat)} has norm {norm:.6g}; expected a unit quaternion (norm 1 +- {_QUAT_TOL:g})")
        y_offset = _reading_number(r.y_offset, "y_offset")
        return Reading(time=time, q=q, dq=dq, quat=quat, gyro=gyro, y_offset=y_offset)

    def observation(self, r: Reading) -> np.ndarray:
        """The policy's observation for reading ``r``, checked by :meth:`check_reading` (updates the
        joint history, replacing it, never changing it in place; the first reading fills it)."""
        q = r.q
        gravity, yaw = quat_gravity_yaw(r.quat)
        if self.q_hist is None:
            self.q_hist = np.tile(q, (self.history, 1))
            self.yaw0 = yaw
        else:
            self.q_hist = np.concatenate([q[None], self.q_hist[:-1]])
        heading = self.heading(yaw, r.y_offset)
        two_pi_phase = 2.0 * np.pi * np.mod(self.phase * self.cycles, 1.0)  # the gait phase (reference.gait_phase)
        return np.concatenate([
            (self.q_hist - self.nominal_q).reshape(-1), gravity, [np.sin(heading), np.cos(heading)], r.gyro,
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

    def _act(self, r: Reading) -> tuple[float, Reading, np.ndarray, np.ndarray]:
        """The start of every controller's step: the reading checked, the time since the last one, the
        observation and the policy's action (finite, clipped to [-1, 1]). A refused reading or a
        non-finite action raises ControllerFault carrying :meth:`hold`, the controller as it was."""
        before = self.__dict__.copy()
        try:
            r = self.check_reading(r)
            elapsed = self.dt if self.last_time is None else r.time - self.last_time
            obs = self.observation(r)
            action = np.asarray(self.policy(obs), np.float64)
            if action.shape != (self.action_size,) or not np.all(np.isfinite(action)):
                raise ControllerFault(f"{self.onnx_path}: action {_show(action)} for this reading; expected"
                                      f" {self.action_size} finite values")
        except ControllerFault as fault:
            self.__dict__.clear()
            self.__dict__.update(before)
            fault.hold = self.hold()
            raise
        return elapsed, r, obs, np.clip(action, -1.0, 1.0)

    def step(self, r: Reading) -> Command:
        """One control period: reading -> observation -> policy -> phase clock -> foot and joint targets.
        A refused reading raises ControllerFault (send its ``hold``; the next good reading goes on)."""
        elapsed, r, obs, action = self._act(r)
        rate = float(unit_interval_map(action[20], self.rate_range, 0.0))
        self.phase = float(np.mod(self.phase + elapsed / self.period * (1.0 + rate), 1.0))
        q, feet = self.targets(action, self.phase)
        self.last_action, self.last_time, self.last_targets = action, r.time, q
        return Command(q=q, kp=self.kp.copy(), kd=self.kd.copy(), action=action, phase=self.phase, feet=feet, observation=obs)


def _reading_number(x: Any, name: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not math.isfinite(x):
        raise ControllerFault(f"Reading.{name}: {_show(x)}; expected a finite number")
    return float(x)


def _reading_array(x: Any, shape: tuple[int, ...], name: str, max_abs: float | None = None) -> np.ndarray:
    try:
        x = np.asarray(x, np.float64)
    except (TypeError, ValueError):
        raise ControllerFault(f"Reading.{name}: {_show(x)}; expected numbers of shape {shape}") from None
    if x.shape != shape:
        raise ControllerFault(f"Reading.{name}: expected shape {shape}, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ControllerFault(f"Reading.{name}: non-finite values {_show(x)}")
    if max_abs is not None and np.abs(x).max() > max_abs:
        raise ControllerFault(f"Reading.{name}: {_show(x)}; expected |values| <= {max_abs:g} rad/s")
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

