"""The C-engine evaluation and the player on a smoke-trained run folder (short trials, a few seconds of sim)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from smoke_run import smoke_run_dir, smoke_run_output

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory)


def _cli(module: str, *args: str, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1", **(env_extra or {})}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=600, env=env)


def test_c_engine_evaluation_end_to_end(run_dir):
    from vian_jax import cli
    from vian_jax.learn.runs import results_path

    overrides = ["engine=mujoco", "eval.time_limit=1.0"]
    proc = _cli("vian_jax.evaluate", str(run_dir), *overrides, "--trials", "2")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    # the command and its two worker processes start quiet (MJX's Warp probe, cli.quiet_third_party)
    assert not [line for line in (proc.stdout + proc.stderr).splitlines() if line.startswith(cli.WARP_LINES)]
    path = results_path(run_dir, overrides)
    assert f"results: {path}" in proc.stdout
    results = json.loads(path.read_text())
    assert results["engine"]["name"] == "mujoco" and results["engine"]["physics_dt_s"] == 0.002
    assert results["num_trials"] == len(results["trials"]) == 2
    assert results["overrides"] == ["eval.time_limit=1.0"]
    for t in results["trials"]:
        assert 0.0 <= t["stamp_consistency"] <= 1.0 and np.isfinite(t["speed"])
        assert t["time"] <= 1.0 + 1e-9
    assert not (run_dir / "eval.json").read_text() == path.read_text()  # the MJX evaluation stays
    # the run trained on the default ground, Table I's steps: the C engine walks the full model with them, randomized
    from vian_jax import config as config_lib
    from vian_jax.learn import sim2sim

    assert results["engine"]["scene"] == "steps"
    assert sim2sim._randomization(config_lib.from_yaml(run_dir / "config.yaml")).on("terrain_steps")


def test_unknown_engine_is_one_error_line(run_dir):
    proc = _cli("vian_jax.evaluate", str(run_dir), "engine=bullet")
    assert proc.returncode != 0
    assert "engine=mjx (default) or engine=mujoco" in proc.stderr + proc.stdout


def test_table_i_reaches_the_mjmodel_and_differs_per_trial(run_dir):
    from vian_jax.learn import sim2sim
    from vian_jax.sim import randomize

    model = sim2sim.c_engine_model("flat")
    setups = sim2sim.sample_trials(model, randomize.RandomizationConfig(), 3, seed=0, physics_dt=0.002)
    masses = []
    for s in setups:
        m = sim2sim.c_engine_model("flat")
        sim2sim.apply_setup(m, s, sim2sim.Perturbation())
        ratio = m.body_mass[1:] / model.body_mass[1:]
        assert np.all((ratio >= 0.8 - 1e-9) & (ratio <= 1.2 + 1e-9))
        assert 0.5 - 1e-9 <= m.geom_friction[0, 0] <= 1.25 + 1e-9
        assert 0 <= s.latency_substeps <= 20 and np.all(np.abs(s.force) <= 3.0)
        masses.append(m.body_mass[1])
    assert len(set(masses)) == 3


def test_push_and_payload_act_on_the_trunk(run_dir):
    from vian_jax.learn import sim2sim

    calm = sim2sim.TrialSetup(fields={}, latency_substeps=0, force=np.zeros(3))
    lateral = {}
    for force in (0.0, 200.0):
        walk = sim2sim.Walk(run_dir, "flat", calm, pert=sim2sim.Perturbation(push_force=force, push_time=0.2))
        for _ in range(20):  # 0.4 s: the push (0.2-0.3 s) and after
            walk.step()
        lateral[force] = float(walk.data.qpos[1])
    # 200 N for 0.1 s is 20 N s on 12.5 kg: about 1.6 m/s sideways, some 0.1 m by 0.4 s
    assert lateral[200.0] - lateral[0.0] > 0.05, lateral
    heavy = sim2sim.Walk(run_dir, "flat", calm, pert=sim2sim.Perturbation(payload=3.0))
    light = sim2sim.c_engine_model("flat")
    assert heavy.model.body_mass[heavy.trunk_id] == pytest.approx(light.body_mass[heavy.trunk_id] + 3.0)


def _play_headless(run_dir, out, *args: str, gl: str | None = None):
    """`python -m vian_jax.play RUN_DIR --seconds 0.5 --out OUT` as on a machine without a display, MUJOCO_GL
    unset (or `gl`): (its output, the video's first frame), checked: 25 frames of 640 x 480, not blank,
    no GLFW lines; or (output, None) after checking the one `[vian_jax] error:` line, exit code 2 and
    no file, where no GL context could be made."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    env.update({"JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1", **({"MUJOCO_GL": gl} if gl else {})})
    proc = subprocess.run([sys.executable, "-m", "vian_jax.play", str(run_dir), "--seconds", "0.5", "--out", str(out), *args],
                          capture_output=True, text=True, timeout=600, env=env)
    assert "GLFW" not in proc.stdout + proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    if proc.returncode != 0:
        lines = [line for line in proc.stderr.splitlines() if line.startswith("[vian_jax] error: play: no video")]
        assert proc.returncode == 2 and len(lines) == 1 and not out.exists(), (proc.returncode, proc.stderr[-3000:])
        assert f"MUJOCO_GL={gl or 'egl'}" in lines[0], lines[0]
        return proc, None
    import cv2

    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 25
    ok, frame = cap.read()
    assert ok and frame.shape == (480, 640, 3) and frame.std() > 5  # a rendered image, not a blank one
    return proc, frame


def test_play_headless_writes_a_video_or_says_why(run_dir, tmp_path):
    """Before: without a display and MUJOCO_GL, play wrote no video, exited 0 and printed GLFW's errors;
    it renders through EGL now, as training does. Where EGL works (the CI machine), the video is written."""
    _play_headless(run_dir, tmp_path / "play.mp4")


def test_play_with_a_backend_that_fails_is_one_line_and_non_zero(run_dir, tmp_path):
    """MUJOCO_GL=osmesa where libOSMesa is missing: one error line naming the backend, exit code 2 (the
    suggestion it used to print, osmesa, fails too); where OSMesa is installed, the video."""
    _play_headless(run_dir, tmp_path / "play.mp4", gl="osmesa")


def test_headless_training_prints_no_glfw_errors(tmp_path_factory):
    """Before: "DISPLAY environment variable is missing", "GLFW library is not initialized", then the video
    rendered in a child process with EGL."""
    err = smoke_run_output(tmp_path_factory, stream="stderr")
    assert "GLFW" not in err, err[-3000:]


def test_terrain_steps_reach_the_full_collision_model():
    from vian_jax.learn import sim2sim
    from vian_jax.sim import randomize
    from vian_jax.sim.robot.model import step_geom_ids

    model = sim2sim.c_engine_model("steps")
    ids = step_geom_ids(model)
    assert ids.size == 10 and model.opt.timestep == 0.002
    assert model.geom_contype.sum() > 0  # sampling through MJX leaves the model's collisions alone
    setups = sim2sim.sample_trials(model, randomize.RandomizationConfig(terrain_steps=True), 2, seed=0, physics_dt=0.002)
    sim2sim.apply_setup(model, setups[0], sim2sim.Perturbation())
    heights, widths = 2 * model.geom_size[ids, 2], 2 * model.geom_size[ids, 0]
    assert np.all((heights >= 0.02) & (heights <= 0.06)) and np.all((widths >= 0.18) & (widths <= 0.23))
    assert np.ptp(heights) > 0  # one draw per step


@pytest.fixture(scope="module")
def flip_run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory, task="backflip")


def test_backflip_c_engine_evaluation_end_to_end(flip_run_dir):
    """The backflip protocol (vian_jax/tasks/backflip/command.py) through the controller in the C engine: the MJX
    evaluation's measures and trial length, from the CLI."""
    from vian_jax.learn.runs import results_path

    proc = _cli("vian_jax.evaluate", str(flip_run_dir), "engine=mujoco", "--trials", "2")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    path = results_path(flip_run_dir, ["engine=mujoco"])
    assert f"results: {path}" in proc.stdout and "land tilt" in proc.stdout  # the backflip table
    results = json.loads(path.read_text())
    mjx = json.loads((flip_run_dir / "eval.json").read_text())
    assert results["task"] == "backflip" and results["engine"]["name"] == "mujoco"
    assert results["engine"]["physics_dt_s"] == 0.002 and "BackflipController" in results["engine"]["policy"]
    assert results["protocol"]["duration_s"] == pytest.approx(mjx["protocol"]["duration_s"])
    assert set(mjx) - {"protocol"} <= set(results)  # every summary measure of the MJX evaluation
    assert results["num_trials"] == len(results["trials"]) == 2
    for t in results["trials"]:
        assert set(mjx["trials"][0]) <= set(t)
        assert np.isfinite(t["max_rotation"]) and t["max_rotation"] > 0.5  # the plan's crouch and push turn it
        assert 1 <= t["steps"] <= round(results["protocol"]["duration_s"] / 0.02)
        assert t["crashed"] == (t["min_body_clearance"] < 0.0)  # the env's crash rule, measured in the C engine
        if t["success"]:
            assert t["landed"] and not t["crashed"] and t["max_rotation"] >= 2 * np.pi - 0.5


def test_collision_off_switches_off_only_the_named_robot_geoms():
    import mujoco

    from vian_jax.learn import sim2sim

    model = sim2sim.c_engine_model("flat")
    calm = sim2sim.TrialSetup(fields={}, latency_substeps=0, force=np.zeros(3))
    sim2sim.apply_setup(model, calm, sim2sim.Perturbation(collision_off=("calf",)))
    names = {g: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom)}
    off = {n for g, n in names.items() if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0}
    assert {f"{leg}_calf_capsule" for leg in ("FR", "FL", "RR", "RL")} <= off
    for g, n in names.items():
        if n.endswith("_foot") or n in ("floor", "trunk_box") or "thigh" in n:
            assert model.geom_contype[g] + model.geom_conaffinity[g] > 0, n


def test_play_ghost_of_a_backflip_by_hand():
    """The flip's reference beside the robot (vian_jax.tasks.backflip.record.trunk_ghost): a trunk box 0.6 m to
    the robot's left pitched nose up by beta_ref about the world y axis, pointers (rod, ball) 0.3 m along its
    nose and 0.2 m along its back and 0.3 m along the robot's nose; the player puts these geoms into a scene."""
    import mujoco

    from vian_jax.learn import play, sim2sim
    from vian_jax.tasks.backflip import record as backflip
    from vian_jax.tasks.backflip.env import pitch_angle

    trunk, half = np.array([1.0, 2.0, 0.3]), (0.13, 0.05, 0.06)
    quarter = backflip.trunk_ghost(trunk, np.eye(3), np.pi / 2, half)
    box, nose_rod, nose_tip, back_rod, back_tip, robot_rod, robot_tip = quarter
    # a quarter turn back: the nose points up, the back backwards (-x)
    assert box.kind == "box" and np.allclose(box.pos, [1.0, 2.6, 0.3]) and np.allclose(box.size, half)
    np.testing.assert_allclose(box.mat, [[0, 0, -1], [0, 1, 0], [1, 0, 0]], atol=1e-12)
    assert nose_rod.kind == back_rod.kind == robot_rod.kind == "capsule" and nose_tip.kind == "sphere"
    np.testing.assert_allclose(nose_tip.pos, [1.0, 2.6, 0.6], atol=1e-12)
    np.testing.assert_allclose(nose_rod.pos, [1.0, 2.6, 0.45], atol=1e-12)
    np.testing.assert_allclose(np.asarray(nose_rod.mat)[:, 2], [0, 0, 1], atol=1e-12)
    assert nose_rod.size[1] == pytest.approx(0.15)  # a capsule's half-length
    np.testing.assert_allclose(back_tip.pos, [0.8, 2.6, 0.3], atol=1e-12)
    np.testing.assert_allclose(robot_tip.pos, [1.3, 2.0, 0.3], atol=1e-12)  # the robot, upright, noses along +x
    np.testing.assert_allclose(robot_rod.pos, [1.15, 2.0, 0.3], atol=1e-12)
    # half a turn: upside down, the nose backwards, the back down
    box, nose_rod, nose_tip, back_rod, back_tip, *_ = backflip.trunk_ghost(trunk, np.eye(3), np.pi, half)
    np.testing.assert_allclose(box.mat, [[-1, 0, 0], [0, 1, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(nose_tip.pos, [0.7, 2.6, 0.3], atol=1e-12)
    np.testing.assert_allclose(back_tip.pos, [1.0, 2.6, 0.1], atol=1e-12)
    for m in (box, nose_rod, back_rod):  # every frame is a rotation
        mat = np.asarray(m.mat)
        assert np.allclose(mat.T @ mat, np.eye(3)) and np.linalg.det(mat) == pytest.approx(1.0)
    # the env's beta of the ghost is the angle it is drawn at
    assert float(pitch_angle(backflip.pitch_rotation(0.7))) == pytest.approx(0.7, abs=1e-6)

    scene = mujoco.MjvScene(sim2sim.c_engine_model("flat"), maxgeom=10)
    play.add_markers(scene, quarter)
    assert scene.ngeom == 7
    g = scene.geoms[0]
    assert g.type == mujoco.mjtGeom.mjGEOM_BOX and scene.geoms[1].type == mujoco.mjtGeom.mjGEOM_CAPSULE
    np.testing.assert_allclose(g.pos, [1.0, 2.6, 0.3], atol=1e-6)
    np.testing.assert_allclose(g.size, half, atol=1e-6)
    np.testing.assert_allclose(np.asarray(g.mat).reshape(3, 3), [[0, 0, -1], [0, 1, 0], [1, 0, 0]], atol=1e-6)
    np.testing.assert_allclose(scene.geoms[2].pos, [1.0, 2.6, 0.6], atol=1e-6)
    np.testing.assert_allclose(np.asarray(scene.geoms[1].rgba), backflip.NOSE_RGBA, atol=1e-6)


def test_play_of_a_backflip_ghosts_the_reference_on_the_env_clock(flip_run_dir):
    """On the smoke flip: the player plays the evaluation's trial by default, and after control period k
    the ghost is pitched by the clip's beta at video time t_0 + k dt / time_scale (the env's "time" clock),
    interpolated here by hand on the reference's grid."""
    from vian_jax import config as config_lib
    from vian_jax.learn import play, sim2sim

    from vian_jax.learn import runs
    from vian_jax.tasks.backflip import record

    walk, markers, steps = play.player(flip_run_dir)
    assert type(walk.ctrl).__name__ == "BackflipController"
    cfg = runs.load_config(flip_run_dir, ["eval.time_limit=null"])  # the backflip's own trial (smoke's is 2 s)
    env = runs.eval_env(cfg, runs.load_reference(flip_run_dir), randomize=False)
    assert steps == record.c_engine_steps(env, cfg)  # the env's plan, hold_time and 1 s: the deploy file's plan agrees
    ecfg = sim2sim.env_config(config_lib.from_yaml(flip_run_dir / "config.yaml"))
    assert ecfg.reward.reference_clock == "time"
    ref = np.load(flip_run_dir / "reference.npz")
    plan = json.loads((flip_run_dir / "policy_deploy.json").read_text())["plan"]
    video_times, scale = plan["video_times"], plan["time_scale"]
    grid = np.linspace(0.0, float(ref["period"]), ref["beta"].shape[0])
    seen = []
    for k in range(1, 41):
        cmd = walk.step()
        box = markers(walk, cmd, k)[0]
        tau = min(video_times[0] + k * walk.ctrl.dt / scale, video_times[-1])
        b = float(np.interp(tau, grid, ref["beta"]))
        np.testing.assert_allclose(box.mat, [[np.cos(b), 0, -np.sin(b)], [0, 1, 0], [np.sin(b), 0, np.cos(b)]], atol=1e-4)
        np.testing.assert_allclose(box.pos, walk.data.qpos[:3] + [0.0, 0.6, 0.0], atol=1e-12)
        seen.append(b)
    assert max(seen) > np.pi  # the reference's flip lies in these 0.8 s


def test_play_headless_writes_a_backflip_video_or_says_why(flip_run_dir, tmp_path):
    out = tmp_path / "play.mp4"
    proc, frame = _play_headless(flip_run_dir, out)
    if frame is not None:
        assert f"{out} (25 frames)" in proc.stdout
        b, g, r = (frame[..., i].astype(int) for i in range(3))
        assert np.sum((r > 150) & (r - g > 50) & (b < 90)) > 20  # the ghost's orange nose arrow is in the picture


def test_play_errors_name_the_run_folder_and_the_task_field(flip_run_dir, tmp_path, monkeypatch, capsys):
    import dataclasses

    from vian_jax import tasks
    from vian_jax.learn import play

    with pytest.raises(SystemExit):
        play.main([str(tmp_path)])
    assert f"{tmp_path}: no config.yaml" in capsys.readouterr().err
    monkeypatch.setitem(tasks.REGISTRY, "backflip", dataclasses.replace(tasks.get("backflip"), play=None))
    with pytest.raises(SystemExit):
        play.main([str(flip_run_dir), "--video"])
    err = capsys.readouterr().err
    assert f"{flip_run_dir / 'config.yaml'}: task 'backflip' has nothing to play" in err and "Task.play" in err
