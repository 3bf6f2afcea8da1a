"""The C-engine evaluation and the player on a smoke-trained run folder (short trials, a few seconds of sim)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from smoke_run import smoke_run_dir

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return smoke_run_dir(tmp_path_factory)


def _cli(module: str, *args: str, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1", **(env_extra or {})}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=600, env=env)


def test_c_engine_evaluation_end_to_end(run_dir):
    from vian_jax import cli
    from vian_jax.learn.evaluate import results_path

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
    from vian_jax import sim2sim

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


def test_play_headless_writes_a_video_or_says_why(run_dir, tmp_path):
    out = tmp_path / "play.mp4"
    proc = _cli("vian_jax.play", str(run_dir), "--seconds", "0.5", "--video", "--out", str(out),
                env_extra={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "DISPLAY": ""})
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    if out.exists():
        import cv2

        cap = cv2.VideoCapture(str(out))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 25
        ok, frame = cap.read()
        assert ok and frame.shape == (480, 640, 3) and frame.std() > 5  # a rendered image, not a blank one
    else:
        lines = [line for line in proc.stdout.splitlines() if "no OpenGL context" in line]
        assert len(lines) == 1, proc.stdout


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
    """The backflip protocol (vian_jax/learn/backflip_eval.py) through the controller in the C engine: the MJX
    evaluation's measures and trial length, from the CLI."""
    from vian_jax.learn.evaluate import results_path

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
