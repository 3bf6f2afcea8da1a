"""The deployed controller (policy.onnx + policy_deploy.json, NumPy and onnxruntime) against the JAX policy
and the MJX gait env it was trained in, on a smoke-trained run folder.

Tolerances: the ONNX graph and the JAX policy agree to 1e-5 on the action (float32 both; the issue's
bound). The controller computes its observation and targets in float64 from the same states, the env
in float32: observations agree to 1e-5, actions to 1e-5, phases to 1e-6, joint targets to 1e-4 rad
(the IK's arccos near the knee's range amplifies float32 round-off).
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from smoke_run import smoke_run_dir

pytestmark = pytest.mark.slow

NUM_ENVS, NUM_STEPS = 4, 250  # 1,000 observations


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory)


@pytest.fixture(scope="module")
def rollout(run_dir):
    """MJX rollouts of the JAX policy (unrandomized): per step the state the robot senses,
    the observation, the JAX action, and the env's phase and joint targets after the step."""
    import jax

    from vian_jax import config as config_lib
    from vian_jax._compat import ensure_brax_compat
    from vian_jax.learn import policy as policy_lib, runs
    from vian_jax.motion.reference import load_reference

    ensure_brax_compat()
    cfg = config_lib.from_yaml(run_dir / "config.yaml")
    env = runs.make_env(cfg, load_reference(run_dir / "reference.npz"), randomize=False)
    policy = policy_lib.make_jax_policy(policy_lib.load_params(run_dir / "policy", env, cfg), env, cfg, deterministic=True)

    @jax.jit
    def run(key):
        first = jax.vmap(env.reset)(jax.random.split(key, NUM_ENVS))

        def step(s, k):
            action, _ = policy(s.obs, k)
            nxt = jax.vmap(env.step)(s, action)
            rec = {"qpos": s.pipeline_state.qpos, "qvel": s.pipeline_state.qvel, "obs": s.obs["state"], "action": action,
                   "phase": nxt.info["phase"], "q_des": nxt.info["ctrl_buffer"][:, 0], "done": nxt.done}
            return nxt, rec

        return jax.lax.scan(step, first, jax.random.split(key, NUM_STEPS))[1]

    out = {k: np.asarray(v) for k, v in run(jax.random.PRNGKey(0)).items()}
    out["policy"] = policy
    return out


def _reading(rec, t, j):
    from vian_jax.sim.deploy import Reading

    qpos, qvel = rec["qpos"][t, j], rec["qvel"][t, j]
    return Reading(time=0.02 * t, q=qpos[7:19], dq=qvel[6:18], quat=qpos[3:7], gyro=qvel[3:6], y_offset=float(qpos[1]))


def test_onnx_matches_jax_policy_on_rollout_observations(run_dir, rollout):
    import jax
    import onnxruntime

    obs = rollout["obs"].reshape(-1, rollout["obs"].shape[-1])
    assert obs.shape[0] == 1000 and np.ptp(obs, axis=0).max() > 0.1  # real, varied observations
    sizes = json.loads((run_dir / "policy" / "network.json").read_text())["observation_size"]
    full = {"state": obs, "privileged_state": np.zeros((obs.shape[0], sizes["privileged_state"][0]), np.float32)}
    want = np.asarray(rollout["policy"](full, jax.random.PRNGKey(0))[0])
    session = onnxruntime.InferenceSession(str(run_dir / "policy.onnx"))
    got = session.run(["action"], {"observation": obs.astype(np.float32)})[0]
    assert got.shape == want.shape == (1000, 21)
    assert np.abs(got - want).max() <= 1e-5, np.abs(got - want).max()


def _same_phase(a: float, b: float) -> bool:
    d = abs(a - b)
    return min(d, 1.0 - d) < 1e-6


def test_controller_agrees_with_the_jax_env_step_by_step(run_dir, rollout):
    from vian_jax.sim.deploy import Controller

    ctrl = Controller.load(run_dir)
    checked = 0
    for j in range(NUM_ENVS):
        ctrl.reset()
        for t in range(NUM_STEPS):
            cmd = ctrl.step(_reading(rollout, t, j))
            where = f"env {j} step {t}"
            np.testing.assert_allclose(cmd.observation, rollout["obs"][t, j], atol=1e-5, err_msg=f"observation, {where}")
            np.testing.assert_allclose(cmd.action, rollout["action"][t, j], atol=1e-5, err_msg=f"action, {where}")
            assert _same_phase(cmd.phase, float(rollout["phase"][t, j])), (where, cmd.phase, rollout["phase"][t, j])
            np.testing.assert_allclose(cmd.q, rollout["q_des"][t, j], atol=1e-4, err_msg=f"joint targets, {where}")
            checked += 1
            if rollout["done"][t, j]:
                break  # the env starts a new episode; the robot would be reset() too
    assert checked >= NUM_STEPS  # at least one whole trial's worth of steps compared


def test_controller_outputs_bounds_and_phase_clock(run_dir, rollout):
    from vian_jax.sim.deploy import Controller

    ctrl = Controller.load(run_dir)
    spec = json.loads((run_dir / "policy_deploy.json").read_text())
    lo, hi = np.asarray(spec["joint_target_range"]).T
    period = spec["reference"]["period_s"]
    phase = spec["init_phase"]
    for t in range(60):
        r = _reading(rollout, t, 0)
        r.time = 0.03 * t  # a slower loop than 50 Hz: the clock follows the readings' time
        cmd = ctrl.step(r)
        assert cmd.q.shape == cmd.kp.shape == cmd.kd.shape == (12,) and cmd.action.shape == (21,)
        assert np.all(np.isfinite(cmd.q)) and np.all((cmd.q >= lo) & (cmd.q <= hi))
        assert np.all(np.abs(cmd.action) <= 1.0)
        elapsed = 0.02 if t == 0 else 0.03  # the first period is the nominal one
        phase = (phase + elapsed / period * (1.0 + 0.3 * cmd.action[20])) % 1.0  # rate_range (-0.3, 0.3)
        assert _same_phase(cmd.phase, phase), (t, cmd.phase, phase)
    np.testing.assert_allclose(cmd.kp, 100.0)
    np.testing.assert_allclose(cmd.kd, np.tile([1.0, 2.0, 2.0], 4))


def test_controller_refuses_bad_readings(run_dir, rollout):
    from vian_jax.sim.deploy import Controller, Reading

    ctrl = Controller.load(run_dir)
    ctrl.step(_reading(rollout, 0, 0))
    bad = _reading(rollout, 1, 0)
    bad.gyro = np.array([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="Reading.gyro: non-finite"):
        ctrl.step(bad)
    late = _reading(rollout, 1, 0)
    late.time = 5.0
    with pytest.raises(ValueError, match="Reading.time"):
        ctrl.step(late)
    with pytest.raises(ValueError, match="Reading.q: expected shape"):
        ctrl.step(Reading(time=0.02, q=np.zeros(11), dq=np.zeros(12), quat=np.array([1.0, 0, 0, 0]), gyro=np.zeros(3)))


def test_deploy_imports_numpy_and_onnxruntime_only(run_dir):
    code = (
        "import sys, numpy as np\n"
        "from vian_jax.sim.deploy import Controller, Reading\n"
        f"c = Controller.load({str(run_dir)!r})\n"
        "cmd = c.step(Reading(time=0.0, q=np.tile([0, 0.9, -1.8], 4), dq=np.zeros(12), quat=np.array([1.0, 0, 0, 0]), gyro=np.zeros(3)))\n"
        "assert np.all(np.isfinite(cmd.q))\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    loaded = set(proc.stdout.split())
    assert "onnxruntime" in loaded and "numpy" in loaded
    assert not loaded & {"jax", "jaxlib", "mujoco", "flax", "brax", "optax", "orbax", "omegaconf"}, sorted(loaded)


def test_missing_deploy_files_are_named(tmp_path):
    from vian_jax.sim.deploy import Controller, DeployFileError

    with pytest.raises(FileNotFoundError, match="policy_deploy.json: no controller file set"):
        Controller.load(tmp_path)
    (tmp_path / "policy_deploy.json").write_text(json.dumps({"format_version": 1, "onnx": {"file": "policy.onnx"}}))
    with pytest.raises(FileNotFoundError, match="policy.onnx: the policy named by"):
        Controller.load(tmp_path)
    (tmp_path / "policy.onnx").write_bytes(b"")
    with pytest.raises(DeployFileError, match="no field 'controller' .*older version.*python -m vian_jax.export"):
        Controller.load(tmp_path)
    spec = {"format_version": 1, "onnx": {"file": "policy.onnx"}, "task": "pronk"}
    for name, why in (("PronkController", "older version of vian_jax names a bare class"),  # an older file's bare name
                      ("os:system", "expected 'vian_jax.<module>:<Class>'"),
                      ("vian_jax.tasks.pronk.controller:PronkController", "cannot import vian_jax.tasks.pronk.controller"),
                      ("vian_jax.sim.deploy:Reading", "no Controller class 'Reading'")):
        (tmp_path / "policy_deploy.json").write_text(json.dumps({**spec, "controller": name}))
        with pytest.raises(DeployFileError, match=f"policy_deploy.json: field 'controller' is {name!r}.*{why}"):
            Controller.load(tmp_path)
    (tmp_path / "policy_deploy.json").write_text(json.dumps({**spec, "task": "gait", "controller": "vian_jax.sim.deploy:Controller"}))
    with pytest.raises(DeployFileError, match="field 'history' missing"):
        Controller.load(tmp_path)


def test_a_controller_is_found_by_its_module_and_class_alone(monkeypatch, tmp_path):
    """A task's controller needs no table entry: a class below Controller in a module of vian_jax
    (a task folder's controller.py) is found by the "module:Class" its deploy file names, and
    loading the backflip's imports no JAX."""
    import subprocess
    import sys
    import types

    from vian_jax import tasks
    from vian_jax.sim import deploy

    module = types.ModuleType("vian_jax.tasks.pronk_test_controller")

    class PronkController(deploy.Controller):
        pass

    module.PronkController = PronkController
    monkeypatch.setitem(sys.modules, module.__name__, module)
    assert deploy.controller_class(f"{module.__name__}:PronkController") is PronkController
    for name in tasks.NAMES:  # each task's own names what its deploy file writes
        written = tasks.get(name).deploy_controller
        if written is not None:
            cls = deploy.controller_class(written)
            assert f"{cls.__module__}:{cls.__name__}" == written
    code = ("import sys; from vian_jax.sim import deploy;"
            " deploy.controller_class('vian_jax.tasks.backflip.controller:BackflipController');"
            " print(sorted(m for m in ('jax', 'mujoco', 'brax') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stderr[-2000:] + proc.stdout


@pytest.mark.parametrize("distribution", ["tanh_normal", "normal"])
def test_onnx_export_of_both_action_distributions(tmp_path, distribution):
    import jax
    import onnxruntime
    from brax.envs.fast import Fast
    from brax.training.acme import running_statistics

    from vian_jax.config import PPOConfig, TrainConfig
    from vian_jax.learn import export, policy as policy_lib

    class FastEnv(Fast):
        dt = 0.02

    env = FastEnv()
    cfg = TrainConfig(ppo=PPOConfig(policy_hidden=[16, 8], value_hidden=[8], policy_distribution=distribution, init_noise_std=0.3))
    _, (norm, policy, value) = policy_lib._template(env, cfg)
    policy = jax.tree.map(lambda x: x + 0.3 * jax.random.normal(jax.random.PRNGKey(3), x.shape), policy)
    obs = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (64, env.observation_size)) * 3.0)
    params = (running_statistics.update(norm, obs), policy, value)
    path = export.export_onnx_policy(tmp_path, params, env, cfg)
    got = onnxruntime.InferenceSession(str(path)).run(["action"], {"observation": obs})[0]
    want = np.asarray(export.onnx_policy_fn(params, env, cfg)(obs))
    assert np.abs(got - want).max() <= 1e-5 and np.abs(got).max() <= 1.0
    assert np.ptp(got) > 0.1  # a policy that moves, not a constant graph


# --------------------------------------------------------------------------------------------
# The backflip controller (BackflipController) against the MJX backflip env, on a smoke-trained
# task=backflip run. Tolerances: no IK here, so the joint targets agree as closely as the
# observation (1e-5); the key-frame index exactly, the segment progress to 1e-5 (float32 sums).

FLIP_ENVS, FLIP_STEPS = 3, 170  # the whole protocol's 3.34 s


@pytest.fixture(scope="module")
def flip_run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory, task="backflip")


@pytest.fixture(scope="module")
def flip_rollout(flip_run_dir):
    import jax

    from vian_jax import config as config_lib
    from vian_jax._compat import ensure_brax_compat
    from vian_jax.learn import policy as policy_lib, runs
    from vian_jax.motion.reference import load_reference

    ensure_brax_compat()
    cfg = config_lib.from_yaml(flip_run_dir / "config.yaml")
    env = runs.make_env(cfg, load_reference(flip_run_dir / "reference.npz"), randomize=False)
    policy = policy_lib.make_jax_policy(policy_lib.load_params(flip_run_dir / "policy", env, cfg), env, cfg, deterministic=True)

    @jax.jit
    def run(key):
        first = jax.vmap(env.reset)(jax.random.split(key, FLIP_ENVS))

        def step(s, k):
            action, _ = policy(s.obs, k)
            nxt = jax.vmap(env.step)(s, action)
            rec = {"qpos": s.pipeline_state.qpos, "qvel": s.pipeline_state.qvel, "obs": s.obs["state"], "action": action,
                   "q_des": nxt.info["targets"], "seg": nxt.info["seg"], "s": nxt.info["s"], "done": nxt.done,
                   "rotation": nxt.metrics["max_rotation"]}
            return nxt, rec

        return jax.lax.scan(step, first, jax.random.split(key, FLIP_STEPS))[1]

    return {k: np.asarray(v) for k, v in run(jax.random.PRNGKey(0)).items()}


def test_backflip_export_writes_the_controller_file_set(flip_run_dir):
    from vian_jax.sim.deploy import Controller
    from vian_jax.tasks.backflip.controller import BackflipController

    spec = json.loads((flip_run_dir / "policy_deploy.json").read_text())
    assert spec["task"] == "backflip" and spec["action_size"] == 13
    assert spec["controller"] == "vian_jax.tasks.backflip.controller:BackflipController"  # the class Controller.load picks
    assert spec["plan"]["roles"] == ["stand", "crouch", "push", "tuck", "reach", "land", "finish"]
    assert len(spec["plan"]["intervals"]) == len(spec["plan"]["poses"]) - 1
    ctrl = Controller.load(flip_run_dir)
    assert isinstance(ctrl, BackflipController) and ctrl.obs_size == spec["observation_size"] == 12 * 3 + 33 + 7 + 1 + 13


def test_backflip_controller_agrees_with_the_jax_env_step_by_step(flip_run_dir, flip_rollout):
    from vian_jax.sim.deploy import Controller

    rec = flip_rollout
    assert rec["rotation"].max() > 3.0  # the rollouts turn over: the clock runs through the whole plan
    ctrl = Controller.load(flip_run_dir)
    checked, keyframes = 0, set()
    for j in range(FLIP_ENVS):
        ctrl.reset()
        for t in range(FLIP_STEPS):
            cmd = ctrl.step(_reading(rec, t, j))
            where = f"env {j} step {t}"
            np.testing.assert_allclose(cmd.observation, rec["obs"][t, j], atol=1e-5, err_msg=f"observation, {where}")
            # the normal policy's mean is unbounded: the env and the ONNX graph clip it to [-1, 1]
            np.testing.assert_allclose(cmd.action, np.clip(rec["action"][t, j], -1, 1), atol=1e-5, err_msg=f"action, {where}")
            assert cmd.keyframe == int(rec["seg"][t, j]), (where, cmd.keyframe, rec["seg"][t, j])
            assert abs(cmd.segment_progress - float(rec["s"][t, j])) < 1e-5, (where, cmd.segment_progress, rec["s"][t, j])
            np.testing.assert_allclose(cmd.q, rec["q_des"][t, j], atol=1e-5, err_msg=f"joint targets, {where}")
            keyframes.add(cmd.keyframe)
            checked += 1
            if rec["done"][t, j]:
                break
    assert checked >= FLIP_STEPS and keyframes >= set(range(1, 7)), (checked, keyframes)  # every segment of the plan


def test_backflip_controller_outputs_bounds_and_clock(flip_run_dir, flip_rollout):
    from vian_jax.sim.deploy import Controller

    ctrl = Controller.load(flip_run_dir)
    spec = json.loads((flip_run_dir / "policy_deploy.json").read_text())
    lo, hi = np.asarray(spec["joint_target_range"]).T
    intervals = np.asarray(spec["plan"]["intervals"])
    np.testing.assert_allclose(ctrl.initial_targets(), spec["plan"]["poses"][0])
    seg, s = 1, 0.0
    for t in range(40):
        r = _reading(flip_rollout, t, 0)
        r.time = 0.01 * t  # a faster loop than 50 Hz: the clock follows the readings' time
        cmd = ctrl.step(r)
        assert cmd.q.shape == cmd.kp.shape == cmd.kd.shape == (12,) and cmd.action.shape == (13,)
        assert np.all(np.isfinite(cmd.q)) and np.all((cmd.q >= lo) & (cmd.q <= hi)) and np.all(np.abs(cmd.action) <= 1.0)
        a = cmd.action[12]
        factor = 1.0 + a * (1.0 if a >= 0 else 0.5)  # interval_range (0.5, 2.0), a = 0 -> 1
        s += (0.02 if t == 0 else 0.01) / (intervals[seg - 1] * factor)
        if s >= 1.0 - 1e-4:
            seg, s = seg + 1, s - 1.0
        assert cmd.keyframe == seg and cmd.segment_progress == pytest.approx(s, abs=1e-9), (t, cmd.keyframe, seg)
    assert seg >= 2  # the clock passed a key frame
    # after the last key frame the action sets the final pose directly: nominal + offset, clipped
    ctrl.seg, ctrl.s = ctrl.num_keys, 0.0
    r = _reading(flip_rollout, 40, 0)
    r.time = 0.40
    cmd = ctrl.step(r)
    offsets = cmd.action[:12] * np.tile([0.1, 0.3, 0.3], 4)  # action.joint_range
    np.testing.assert_allclose(cmd.q, np.clip(np.asarray(spec["plan"]["poses"][-1]) + offsets, lo, hi), atol=1e-12)
    assert cmd.keyframe == ctrl.num_keys and cmd.segment_progress == 0.0
