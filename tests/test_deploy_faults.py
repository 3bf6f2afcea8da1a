"""The deployed controller refuses what it cannot run (docs/deploy.md, "What the controller refuses,
and its fault mode").

Every field of a smoke-trained run's policy_deploy.json is edited to a value it cannot take (the
table `BAD_FIELDS`; `test_every_field_of_the_deploy_file_has_a_refusal_case` keeps it complete): one
DeployFileError line naming the file and the field. A damaged policy.onnx (flipped bytes, cut,
empty, NaN weights), with or without the SHA-256 the deploy file records, or one outside the run
folder, is refused by name. Every field of a reading (`BAD_READINGS`, complete), and a non-finite
action of the policy, raise ControllerFault carrying the hold command, and leave the controller as
it was before the reading. The backflip controller's own fields and its readings likewise.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from smoke_run import smoke_run_dir

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory)


@pytest.fixture(scope="module")
def spec(run_dir) -> dict:
    return json.loads((run_dir / "policy_deploy.json").read_text())


def _folder(run_dir: Path, where: Path, spec: dict | None = None) -> Path:
    """A controller file set in ``where`` (policy.onnx copied from the run, ``spec`` as its deploy file)."""
    where.mkdir(parents=True, exist_ok=True)
    shutil.copy(run_dir / "policy.onnx", where / "policy.onnx")
    if spec is None:
        shutil.copy(run_dir / "policy_deploy.json", where / "policy_deploy.json")
    else:
        (where / "policy_deploy.json").write_text(json.dumps(spec))
    return where


def _set(spec: dict, key: str, value) -> dict:
    out = copy.deepcopy(spec)
    *parents, last = key.split(".")
    d = out
    for p in parents:
        d = d[p]
    d[last] = value(d[last]) if callable(value) else value
    return out


def _leaves(d: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in d.items():
        out |= _leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
    return out


NAN = math.nan

#: (field, edit: a value or a function of the field's value, what the message says after the field).
BAD_FIELDS = [
    ("format_version", 2, r"format_version 2, expected 1"),
    ("task", "", r"field 'task' is ''; expected a non-empty string"),
    ("clip", 5, r"field 'clip' is 5; expected a non-empty string"),
    ("variant", None, r"field 'variant' is None; expected a non-empty string"),
    ("controller", "os:system", r"field 'controller' is 'os:system'; expected 'vian_jax.<module>:<Class>'"),
    ("onnx.file", "../outside.onnx", r"field 'onnx.file' is '../outside.onnx', which lies outside the run folder"),
    ("onnx.input", "obs", r"field 'onnx.input' is 'obs' .*policy.onnx has inputs \[\('observation', \['batch', 79\]\)\]; expected one input 'obs'"),
    ("onnx.output", "act", r"field 'onnx.output' is 'act' .*policy.onnx has outputs \[\('action', \['batch', 21\]\)\]; expected an output 'act'"),
    ("onnx.sha256", "0" * 64, r"policy.onnx: SHA-256 [0-9a-f]{64} differs from the 0{64} that .*policy_deploy.json records"),
    ("onnx.normalization", 0, r"field 'onnx.normalization' is 0; expected a non-empty string"),
    ("observation_size", 80, r"observation_size 80 / action_size 21 do not match the gait layout"),
    ("action_size", 20, r"observation_size 79 / action_size 20 do not match the gait layout"),
    ("control_dt_s", 0.0, r"field 'control_dt_s' is 0.0; expected a finite number in \(0, 0.1\]"),
    ("history", 0, r"field 'history' is 0; expected a whole number >= 1"),
    ("joint_names", lambda v: v[::-1], r"field 'joint_names' is \['RL_calf_joint'.*expected \['FR_hip_joint'"),
    ("nominal_joints", [0.0] * 12, r"field 'nominal_joints' is .*expected a pose inside 'joint_target_range'"),
    ("legs.hip_offsets", lambda v: [[-x, y, z] for x, y, z in v], r"field 'legs.hip_offsets' .*expected the hips"),
    ("legs.leg_sides", [1, 1, 1, 1], r"field 'legs.leg_sides' is \[1.0, 1.0, 1.0, 1.0\]; expected \[-1, 1, -1, 1\] \(legs \['FR', 'FL', 'RR', 'RL'\]\)"),
    ("legs.hip_length", -0.085, r"field 'legs.hip_length' is -0.085; expected a finite number in \(0, 1\]"),
    ("legs.l_thigh", 0, r"field 'legs.l_thigh' is 0; expected a finite number in \(0, 1\]"),
    ("legs.l_calf", NAN, r"field 'legs.l_calf' is nan; expected a finite number in \(0, 1\]"),
    ("legs.joint_lower", lambda v: [x + 5.0 for x in v], r"fields 'legs.joint_lower' .* expected each lower limit below"),
    ("legs.joint_upper", lambda v: [x - 5.0 for x in v], r"fields 'legs.joint_lower' .* expected each lower limit below"),
    ("joint_target_range", lambda v: [[hi, lo] for lo, hi in v], r"field 'joint_target_range' .*expected \[low, high\] per joint with low < high"),
    ("kp", lambda v: [-100.0] * len(v), r"field 'kp' is \[-100.0, .*expected every value in \(0, 1000\]"),
    ("kd", lambda v: [NAN] + v[1:], r"field 'kd' has non-finite values \[nan, .*expected finite numbers"),
    ("torque_limit", lambda v: [-x for x in v], r"field 'torque_limit' is \[-33.5, .*expected every value in \(0, 100\]"),
    ("mujoco_version", 4, r"field 'mujoco_version' is 4; expected a non-empty string"),
    ("observation_layout", lambda v: v[1:], r"field 'observation_layout' is .*expected \['joint_pos_history"),
    ("init_phase", 1.5, r"field 'init_phase' is 1.5; expected a finite number in \[0, 1\)"),
    ("action.scale_range", lambda v: v[::-1], r"field 'action.scale_range' is \[1.5, 0.5\]; expected \[low, high\] with 0 <= low <= 1 <= high"),
    ("action.offset_max", [10.0, 10.0, 10.0], r"field 'action.offset_max' is \[10.0, 10.0, 10.0\]; expected every value in \[0, 0.4\]"),
    ("action.rate_range", [-1.5, 0.3], r"field 'action.rate_range' is \[-1.5, 0.3\]; expected \[low, high\] with -1 < low <= 0 <= high"),
    ("steering.gain", -1.0, r"field 'steering.gain' is -1.0; expected a finite number >= 0"),
    ("steering.max_heading", 2.0, r"field 'steering.max_heading' is 2.0; expected a finite number in \(0, 1.5708\)"),
    ("reference.foot", lambda v: [[[NAN, NAN]] + v[0][1:]] + v[1:], r"field 'reference.foot' has non-finite values"),
    ("reference.period_s", -1.0, r"field 'reference.period_s' is -1.0; expected a finite number > 0"),
    ("reference.periodic", False, r"field 'reference.periodic' is False; expected true"),
    ("reference.cycles", 0, r"field 'reference.cycles' is 0; expected a whole number >= 1"),
    ("foot_order", ["FL", "FR", "RR", "RL"], r"field 'foot_order' is \['FL', 'FR', 'RR', 'RL'\]; expected \['FR', 'FL', 'RR', 'RL'\]"),
    ("nominal_feet", lambda v: [[x + 10.0, y, z] for x, y, z in v], r"field 'nominal_feet' is .*expected the feet of 'nominal_joints'"),
]
#: More values the issue names, beyond one per field.
MORE_BAD = [
    ("reference.period_s", 0.0, r"field 'reference.period_s' is 0.0; expected a finite number > 0"),
    ("reference.period_s", 0.01, r"field 'reference.period_s' is 0.01 s for 1 cycle\(s\); expected at least 2 control periods"),
    ("reference.foot", lambda v: [[[x + 10.0, z] for x, z in feet] for feet in v], r"field 'reference.foot' is an array of shape \(100, 4, 2\) \(10.* at index \[0, 0, 0\]\); expected every value in \[-0.4, 0.4\]"),
    ("reference.cycles", 1.5, r"field 'reference.cycles' is 1.5; expected a whole number"),
    ("control_dt_s", NAN, r"field 'control_dt_s' is nan; expected a finite number"),
    ("kp", "100", r"field 'kp' has shape \(\), expected numbers of shape \(12,\)"),
    ("onnx.file", "/etc/hostname", r"field 'onnx.file' is '/etc/hostname', which lies outside the run folder"),
    ("onnx.sha256", "not a digest", r"field 'onnx.sha256' is 'not a digest'; expected 64 lowercase hex digits"),
    ("legs", [], r"field 'legs' is \[\]; expected an object holding 'hip_offsets'"),
    ("reference.foot", [[[0.0, 0.0]] * 4], r"field 'reference.foot' has 1 sample\(s\); expected \(n, 4, 2\) with n >= 2"),
]


def test_every_field_of_the_deploy_file_has_a_refusal_case(spec):
    assert _leaves(spec) == {field for field, _, _ in BAD_FIELDS}


@pytest.mark.parametrize("field, edit, message", BAD_FIELDS + MORE_BAD, ids=[f"{f}-{i}" for i, (f, _, _) in enumerate(BAD_FIELDS + MORE_BAD)])
def test_a_bad_field_is_one_error_naming_the_file_and_the_field(run_dir, spec, tmp_path, field, edit, message):
    """Before: negative period_s, kp -100, kd NaN, swapped joint ranges, NaN reference foot, l_thigh 0,
    feet 10 m away, swapped scale_range, cycles 0 and a negative torque limit were used as given."""
    from vian_jax.sim.deploy import Controller, DeployFileError

    folder = _folder(run_dir, tmp_path / "run", _set(spec, field, edit))
    shutil.copy(run_dir / "policy.onnx", tmp_path / "outside.onnx")
    with pytest.raises(DeployFileError, match=message) as err:
        Controller.load(folder)
    text = str(err.value)
    assert "\n" not in text and (str(folder / "policy_deploy.json") in text or str(folder / "policy.onnx") in text), text


def test_the_run_file_itself_loads_and_a_correct_sha256_is_accepted(run_dir, spec, tmp_path):
    from vian_jax.sim.deploy import Controller, file_sha256

    Controller.load(run_dir)
    digest = file_sha256(run_dir / "policy.onnx")
    Controller.load(_folder(run_dir, tmp_path / "run", _set(spec, "onnx", lambda v: {**v, "sha256": digest})))


def _flip(data: bytes) -> bytes:
    return data[:16] + bytes(b ^ 0xFF for b in data[16:80]) + data[80:]


@pytest.mark.parametrize("recorded", [True, False], ids=["sha256-recorded", "no-sha256"])
@pytest.mark.parametrize("damage", ["flipped", "cut", "empty"])
def test_a_damaged_policy_onnx_is_one_line_naming_it(run_dir, spec, tmp_path, damage, recorded):
    """Before: onnxruntime's own errors, with the C++ source paths they name. A file that records no
    SHA-256 (written before the field) is caught when onnxruntime cannot load it."""
    from vian_jax.sim.deploy import Controller, DeployFileError

    assert "sha256" in spec["onnx"]  # the export records it
    folder = _folder(run_dir, tmp_path / "run", spec if recorded else _set(spec, "onnx", lambda v: {k: x for k, x in v.items() if k != "sha256"}))
    data = (folder / "policy.onnx").read_bytes()
    (folder / "policy.onnx").write_bytes({"flipped": _flip(data), "cut": data[: len(data) // 2], "empty": b""}[damage])
    with pytest.raises(DeployFileError) as err:
        Controller.load(folder)
    text = str(err.value)
    assert text.startswith(f"{folder / 'policy.onnx'}: ") and "\n" not in text and ".cc" not in text, text
    assert "python -m vian_jax.export" in text
    if damage == "empty":
        assert "empty file (0 bytes)" in text
    else:
        assert ("SHA-256" if recorded else "not a loadable ONNX model") in text, text


def _nan_policy(run_dir: Path, where: Path) -> Path:
    """policy.onnx with one weight of its first layer NaN (every action non-finite)."""
    import onnx
    from onnx import numpy_helper

    model = onnx.load(str(run_dir / "policy.onnx"))
    for init in model.graph.initializer:
        w = numpy_helper.to_array(init)
        if w.ndim == 2 and w.dtype == np.float32:
            w = w.copy()
            w[0, :] = np.nan
            init.CopyFrom(numpy_helper.from_array(w, init.name))
            break
    else:
        raise AssertionError("no weight matrix in policy.onnx")
    path = where / "nan_policy.onnx"
    onnx.save(model, str(path))
    return path


def test_a_policy_with_non_finite_weights_is_refused_on_load(run_dir, spec, tmp_path):
    """Even where the deploy file records the damaged policy's own SHA-256."""
    from vian_jax.sim.deploy import Controller, DeployFileError, file_sha256

    nan_policy = _nan_policy(run_dir, tmp_path)
    folder = _folder(run_dir, tmp_path / "run", _set(spec, "onnx.sha256", file_sha256(nan_policy)))
    shutil.move(nan_policy, folder / "policy.onnx")
    with pytest.raises(DeployFileError, match=r"policy.onnx: the policy's action for a zero observation is \[nan"):
        Controller.load(folder)


# --------------------------------------------------------------------------------------------
# Readings


def _stand(spec: dict, t: float, **change):
    from vian_jax.sim.deploy import Reading

    fields = dict(time=t, q=np.asarray(spec["nominal_joints"]) + 0.01 * np.sin(np.arange(12) + 10 * t), dq=np.zeros(12),
                  quat=np.array([1.0, 0.0, 0.0, 0.0]), gyro=np.array([0.0, 0.01, 0.0]), y_offset=0.01 * t)
    return Reading(**{**fields, **change})


def _q_with(spec: dict, joint: int, value: float) -> np.ndarray:
    q = np.asarray(spec["nominal_joints"], np.float64).copy()
    q[joint] = value
    return q


#: (field, bad value, message). Before: a NaN y_offset and an all-zero quaternion became finite joint
#: targets (a NumPy RuntimeWarning only), joint readings of 1e6 rad were accepted.
BAD_READINGS = [
    ("time", NAN, r"Reading.time: nan; expected a finite number"),
    ("time", 0.04 + 5.0, r"Reading.time: 5.04 is 5.0200 s after the last reading"),
    ("q", lambda s: _q_with(s, 2, 1e6), r"Reading.q: FR_calf_joint at 1e\+06 rad lies beyond the joint's reach; expected \[-2.8965, -0.7163\] rad \(its limits \+- 0.2\)"),
    ("q", lambda s: _q_with(s, 4, 4.18879 + 0.3), r"Reading.q: FL_thigh_joint at 4.48879 rad lies beyond the joint's reach"),
    ("q", lambda s: _q_with(s, 0, NAN), r"Reading.q: non-finite values"),
    ("q", np.zeros(11), r"Reading.q: expected shape \(12,\), got \(11,\)"),
    ("dq", np.full(12, 1e6), r"Reading.dq: .*expected \|values\| <= 100 rad/s"),
    ("dq", np.full(12, NAN), r"Reading.dq: non-finite values"),
    ("quat", np.zeros(4), r"Reading.quat: \[0.0, 0.0, 0.0, 0.0\] has norm 0; expected a unit quaternion \(norm 1 \+- 0.01\)"),
    ("quat", np.array([2.0, 0.0, 0.0, 0.0]), r"Reading.quat: .* has norm 2; expected a unit quaternion"),
    ("quat", np.array([NAN, 0.0, 0.0, 1.0]), r"Reading.quat: non-finite values"),
    ("gyro", np.array([0.0, NAN, 0.0]), r"Reading.gyro: non-finite values"),
    ("gyro", np.array([0.0, 1e5, 0.0]), r"Reading.gyro: .*expected \|values\| <= 100 rad/s"),
    ("y_offset", NAN, r"Reading.y_offset: nan; expected a finite number"),
    ("y_offset", "0.1", r"Reading.y_offset: '0.1'; expected a finite number"),
]


def test_every_field_of_a_reading_has_a_refusal_case():
    import dataclasses

    from vian_jax.sim.deploy import Reading

    assert {f.name for f in dataclasses.fields(Reading)} == {field for field, _, _ in BAD_READINGS}


@pytest.mark.parametrize("field, bad, message", BAD_READINGS, ids=[f"{f}-{i}" for i, (f, _, _) in enumerate(BAD_READINGS)])
def test_a_bad_reading_is_a_fault_holding_the_last_targets_and_changes_nothing(run_dir, spec, field, bad, message):
    from vian_jax.sim.deploy import Controller, ControllerFault

    ctrl, twin = Controller.load(run_dir), Controller.load(run_dir)
    for t in (0.0, 0.02):
        sent = ctrl.step(_stand(spec, t))
        twin.step(_stand(spec, t))
    value = bad(spec) if callable(bad) else bad
    with pytest.raises(ControllerFault, match=message) as err:
        ctrl.step(_stand(spec, 0.04, **{field: value}))
    assert "\n" not in str(err.value)
    np.testing.assert_array_equal(err.value.hold.q, sent.q)  # the fault mode: the last targets sent, with the gains
    np.testing.assert_array_equal(err.value.hold.kp, spec["kp"])
    np.testing.assert_array_equal(err.value.hold.kd, spec["kd"])
    a, b = ctrl.step(_stand(spec, 0.04)), twin.step(_stand(spec, 0.04))  # as if the bad reading never came
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.observation, b.observation)
    assert a.phase == b.phase


def test_a_fault_before_the_first_period_holds_the_standing_targets(run_dir, spec):
    from vian_jax.sim.deploy import Controller, ControllerFault

    ctrl = Controller.load(run_dir)
    with pytest.raises(ControllerFault, match="Reading.quat") as err:
        ctrl.step(_stand(spec, 0.0, quat=np.zeros(4)))
    np.testing.assert_array_equal(err.value.hold.q, ctrl.initial_targets())


def test_a_non_finite_action_is_a_fault_never_a_zero_action(run_dir, spec, tmp_path):
    """Before: NaN actions became 0 (finite joint targets of the zero action)."""
    import onnxruntime

    from vian_jax.sim.deploy import Controller, ControllerFault

    ctrl, twin = Controller.load(run_dir), Controller.load(run_dir)
    sent = ctrl.step(_stand(spec, 0.0))
    twin.step(_stand(spec, 0.0))
    good = ctrl.session
    ctrl.session = onnxruntime.InferenceSession(str(_nan_policy(run_dir, tmp_path)), providers=["CPUExecutionProvider"])
    with pytest.raises(ControllerFault, match=r"policy.onnx: action \[nan, .*expected 21 finite values") as err:
        ctrl.step(_stand(spec, 0.02))
    np.testing.assert_array_equal(err.value.hold.q, sent.q)
    ctrl.session = good
    a, b = ctrl.step(_stand(spec, 0.02)), twin.step(_stand(spec, 0.02))
    np.testing.assert_array_equal(a.observation, b.observation)
    assert a.phase == b.phase


def test_the_controller_names_the_joints_as_the_model_does():
    from vian_jax.sim import deploy
    from vian_jax.sim.robot import constants

    assert deploy.JOINT_NAMES == constants.JOINT_NAMES and deploy.LEG_NAMES == constants.LEG_NAMES


# --------------------------------------------------------------------------------------------
# The backflip controller: its own fields, and the same reading checks and fault mode


@pytest.fixture(scope="module")
def flip_run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory, task="backflip")


#: (field, edit, message) of the fields the backflip controller reads beyond the shared ones.
BAD_FLIP_FIELDS = [
    ("plan.poses", lambda v: [[NAN] * 12] + v[1:], r"field 'plan.poses' has non-finite values"),
    ("plan.poses", lambda v: v[:1], r"field 'plan.poses' has 1 key frame\(s\); expected \(K, 12\) with K >= 2"),
    ("plan.intervals", lambda v: [0.0] + v[1:], r"field 'plan.intervals' is \[0.0, .*expected every value > 0"),
    ("plan.intervals", lambda v: v[1:], r"field 'plan.intervals' has shape \(5,\), expected numbers of shape \(6,\)"),
    ("action.joint_range", [-0.1, 0.3, 0.3], r"field 'action.joint_range' is \[-0.1, 0.3, 0.3\]; expected every value in \[0, 1\]"),
    ("action.interval_range", [2.0, 0.5], r"field 'action.interval_range' is \[2.0, 0.5\]; expected \[low, high\] with 0 < low <= 1 <= high"),
    ("kp", lambda v: [NAN] * 12, r"field 'kp' has non-finite values \[nan, "),
]


@pytest.mark.parametrize("field, edit, message", BAD_FLIP_FIELDS, ids=[f"{f}-{i}" for i, (f, _, _) in enumerate(BAD_FLIP_FIELDS)])
def test_a_bad_backflip_field_is_one_error_naming_the_file_and_the_field(flip_run_dir, tmp_path, field, edit, message):
    from vian_jax.sim.deploy import Controller, DeployFileError

    spec = json.loads((flip_run_dir / "policy_deploy.json").read_text())
    folder = _folder(flip_run_dir, tmp_path / "run", _set(spec, field, edit))
    with pytest.raises(DeployFileError, match=message) as err:
        Controller.load(folder)
    assert "\n" not in str(err.value) and str(folder / "policy_deploy.json") in str(err.value)


def test_a_bad_backflip_reading_is_a_fault_holding_the_last_targets(flip_run_dir):
    from vian_jax.sim.deploy import Controller, ControllerFault

    spec = json.loads((flip_run_dir / "policy_deploy.json").read_text())
    ctrl, twin = Controller.load(flip_run_dir), Controller.load(flip_run_dir)
    with pytest.raises(ControllerFault, match=r"Reading.quat: .* has norm 0") as err:
        ctrl.step(_stand(spec, 0.0, quat=np.zeros(4)))
    np.testing.assert_array_equal(err.value.hold.q, ctrl.initial_targets())  # the standing key frame
    sent = ctrl.step(_stand(spec, 0.0))
    twin.step(_stand(spec, 0.0))
    with pytest.raises(ControllerFault, match=r"Reading.q: FR_calf_joint at 1e\+06 rad") as err:
        ctrl.step(_stand(spec, 0.02, q=_q_with(spec, 2, 1e6)))
    np.testing.assert_array_equal(err.value.hold.q, sent.q)
    np.testing.assert_array_equal(err.value.hold.kp, spec["kp"])
    a, b = ctrl.step(_stand(spec, 0.02)), twin.step(_stand(spec, 0.02))
    np.testing.assert_array_equal(a.observation, b.observation)
    assert (a.keyframe, a.segment_progress, a.pitch) == (b.keyframe, b.segment_progress, b.pitch)
