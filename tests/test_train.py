"""End to end through the CLI at smoke size: train, checkpoint, export, evaluate, resume, the X11 variant."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from smoke_run import GAIT_ARGS, smoke_run_dir, smoke_run_output

from vian_jax import config as config_lib
from vian_jax.learn import runs

pytestmark = pytest.mark.slow

EVAL_KEYS = ("success_rate", "mean_speed", "mean_stamp_consistency", "mean_movement_consistency")


def _cli(module: str, *args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, f"{module} {' '.join(args)} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> tuple[Path, str]:
    """`python -m vian_jax.train gait=horse preset=smoke`: the session's shared run folder (read only) and output."""
    return smoke_run_dir(tmp_path_factory), smoke_run_output(tmp_path_factory)


def test_smoke_trains_end_to_end(smoke_run, tmp_path_factory):
    run_dir, out = smoke_run
    assert "steps/s" in out and "ETA" in out and "compiled" in out
    assert "preset=smoke: every stage ran end to end" in out  # and what it cannot show
    noise = [n for n in ("No OpenGL_accelerate", "Failed to import warp", "Using JAX default device") if n in out]
    assert not noise, f"third-party start-up lines between ours: {noise}"
    cfg = runs.load_config(run_dir)  # prepared: its env and evaluation as the task's dataclasses
    assert cfg.clip == "horse_walk" and cfg.variant == "vian"
    assert (run_dir / "reference.npz").exists()
    assert list((run_dir / "checkpoints").iterdir()), "no checkpoint written"
    assert list((run_dir / "tb").iterdir()), "no TensorBoard log"
    assert (run_dir / "rollout.mp4").stat().st_size > 10_000, "no rollout video"
    figures = {p.name for p in (run_dir / "figures").iterdir()}  # drawn in a thread during the epochs
    assert {"decomposition_x.png", "decomposition_z.png", "cycle.png", "gait.png", "contact.png", "motion.png"} <= figures
    phases = json.loads((run_dir / "timings.json").read_text())["phases_s"]
    assert list(phases)[:4] == ["start", "config", "reference", "env"] and "figures" in phases, phases
    assert "where the time went: start" in out
    errors = smoke_run_output(tmp_path_factory, stream="stderr")
    assert "not compiled during training" not in errors and "figures not written" not in errors, errors[-2000:]
    rows = [json.loads(l) for l in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == cfg.ppo.num_epochs
    assert any(k.startswith("episode/reward/") for k in rows[-1]), sorted(rows[-1])
    results = json.loads((run_dir / "eval.json").read_text())
    for k in EVAL_KEYS:
        assert k in results and np.isfinite(results[k]), (k, results.get(k))
    assert results["num_trials"] == cfg.eval.num_trials == len(results["trials"])
    assert 0.0 <= results["mean_stamp_consistency"] <= 1.0


def test_the_evaluation_compiled_during_training_fits_the_trained_policy(smoke_run):
    """Training compiles its evaluation's rollout with the network's initial parameters
    (train.LaterEvaluation); the trained policy, loaded from the run folder, must have the same
    program key, or the evaluation compiles again (and the time saved is lost)."""
    from vian_jax.learn import policy, runs
    from vian_jax.sim import rollout
    from vian_jax.tasks.gait.record import gait_trace

    run_dir, _ = smoke_run
    cfg = runs.load_config(run_dir)
    env = runs.eval_env(cfg, runs.load_reference(run_dir))
    trained = runs.load_policy(run_dir, env, cfg)
    ahead = policy.make_jax_policy(policy.template_params(env, cfg), env, cfg, deterministic=cfg.eval.deterministic)

    def key(p):
        return rollout._program_key(cfg.eval.num_trials, 250, env.randomization_fn, gait_trace, p)

    assert env.randomization_fn is env.randomization_fn  # one function object per env
    assert key(trained) == key(ahead)
    other = policy.make_jax_policy(policy.template_params(env, cfg), env, cfg, deterministic=not cfg.eval.deterministic)
    assert key(other) != key(ahead)  # the key can tell networks apart


def test_exported_numpy_policy_matches_jax(smoke_run):
    import jax

    from vian_jax.learn import export, policy as policy_lib, runs
    from vian_jax.motion.reference import load_reference

    run_dir, _ = smoke_run
    cfg = config_lib.from_yaml(run_dir / "config.yaml")
    env = runs.make_env(cfg, load_reference(run_dir / "reference.npz"))
    params = policy_lib.load_params(run_dir / "policy", env, cfg)
    jax_policy = policy_lib.make_jax_policy(params, env, cfg, deterministic=True)
    obs = jax.jit(env.reset)(jax.random.PRNGKey(0)).obs
    want, _ = jax_policy(obs, jax.random.PRNGKey(1))
    state_obs = obs["state"] if isinstance(obs, dict) else obs
    got = export.NumpyPolicy(run_dir / "policy_export.npz")(np.asarray(state_obs))
    np.testing.assert_allclose(got, np.asarray(want), atol=1e-5)


def test_resume_continues_from_checkpoint(smoke_run, tmp_path):
    import shutil

    run_dir, _ = smoke_run
    copy = tmp_path / "resumed"
    shutil.copytree(run_dir, copy)
    cfg = config_lib.from_yaml(copy / "config.yaml")
    longer = cfg.ppo.num_timesteps * (cfg.ppo.num_epochs + 1) // cfg.ppo.num_epochs  # one epoch more
    before = sorted(int(p.name) for p in (copy / "checkpoints").iterdir() if p.name.isdigit())
    # (safe resume keys; the video is tested above; config.yaml itself is vouched for by the run's manifest)
    out = _cli("vian_jax.train", f"resume={copy}", f"ppo.num_timesteps={longer}", "video=false").stdout
    after = sorted(int(p.name) for p in (copy / "checkpoints").iterdir() if p.name.isdigit())
    assert f"epoch {cfg.ppo.num_epochs + 1:>3}" in out and "epoch   1" not in out, out
    assert after[-1] > before[-1]


def test_x11_variant_evaluates_open_loop(tmp_path):
    run_dir = tmp_path / "x11"
    # also the command line's one override for flat ground: env.scene=flat alone (terrain_steps null follows it)
    out = _cli("vian_jax.train", "gait=dog", "variant=x11", "preset=smoke", "video=false", "env.scene=flat",
               f"run_dir={run_dir}").stdout
    assert "open loop" in out
    stored = config_lib.from_yaml(run_dir / "config.yaml").env
    assert stored["scene"] == "flat" and stored["randomization"]["terrain_steps"] is None
    assert not (run_dir / "checkpoints").exists()
    results = json.loads((run_dir / "eval.json").read_text())
    assert results["variant"] == "x11"
    assert all(np.isfinite(results[k]) for k in EVAL_KEYS)
    again = _cli("vian_jax.evaluate", str(run_dir)).stdout
    assert "x11" in again
    own = (run_dir / "eval.json").read_text()
    # overrides the compiled rollout takes as data (the seed) or leaves to the measures (the distance)
    changed = _cli("vian_jax.evaluate", str(run_dir), "eval.distance=0.5", "eval.seed=5").stdout
    out = run_dir / "eval_eval.distance-0.5_eval.seed-5.json"
    assert str(out) in changed
    res = json.loads(out.read_text())
    assert res["protocol"]["distance_m"] == 0.5 and res["protocol"]["seed"] == 5
    assert res["overrides"] == ["eval.distance=0.5", "eval.seed=5"]
    assert (run_dir / "eval.json").read_text() == own  # the run's own evaluation is kept
    bad = subprocess.run([sys.executable, "-m", "vian_jax.evaluate", str(run_dir), "seed5"], capture_output=True,
                         text=True, timeout=300, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert bad.returncode != 0 and "expected key=value" in bad.stderr


def test_existing_run_dir_is_not_overwritten(smoke_run):
    run_dir, _ = smoke_run
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", "preset=smoke", f"run_dir={run_dir}"],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode != 0
    assert "exists and is not empty" in proc.stderr


def test_unknown_env_field_is_a_clear_error_before_anything_is_written(tmp_path):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    run_dir = tmp_path / "bad"
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", "preset=smoke", "env.sim_dtt=0.004", f"run_dir={run_dir}"],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "[vian_jax] error: env (gait task): unknown field 'sim_dtt'; expected one of [" in proc.stderr
    assert "Traceback" not in proc.stderr and not (run_dir / "config.yaml").exists()


def test_notebook_config_equals_cli_config(smoke_run):
    from vian_jax.learn import runs

    run_dir, _ = smoke_run
    stored = runs.load_config(run_dir)
    composed = config_lib.compose([*GAIT_ARGS, "preset=smoke", f"run_dir={run_dir}"])
    assert runs.prepare(composed) == stored


def test_config_yaml_records_the_full_env_config(tmp_path):
    """A run keeps its physics step, rewards and ranges when a later version changes a default."""
    import warnings

    import yaml

    from vian_jax import tasks
    from vian_jax.learn import runs, train
    from vian_jax.sim.envs import base

    overrides = {"sim_dt": 0.004, "reward": {"scales": {"motion": 2.0}}}
    cfg = config_lib.compose(["gait=horse", "env.sim_dt=0.004", "env.reward.scales.motion=2", f"run_dir={tmp_path / 'run'}"])
    cfg, run_dir, _ = train._prepare_run_dir(cfg)
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text(config_lib.to_yaml(cfg))  # as train.run writes it
    stored = yaml.safe_load((run_dir / "config.yaml").read_text())["env"]
    assert stored["sim_dt"] == 0.004 and stored["ctrl_dt"] == 0.02
    assert stored["reward"]["scales"]["motion"] == 2.0 and stored["reward"]["scales"]["stamp"] == 1.0
    assert stored["randomization"]["latency_range"] == [0.0, 0.04] and stored["steering"]["gain"] == 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a full record raises no warning
        loaded = runs.load_config(run_dir)
    assert loaded.env == base.apply_overrides(tasks.default_config("gait"), overrides, "test")
    assert runs.make_env(loaded, None, randomize=False).n_substeps == 5


@pytest.mark.parametrize("drop, field", [("env", "env.sim_dt"), ("scene", "env.scene"), ("reference", "reference")])
def test_a_run_folder_of_an_older_version_is_refused_in_one_line(tmp_path, drop, field):
    """A config.yaml without the fields every run folder records now (the env's full configuration, its
    scene, the reference's indexing) is refused by name, by the loader and by `python -m vian_jax.evaluate`."""
    import yaml

    from vian_jax.learn import runs

    cfg = config_lib.compose(["gait=horse", f"run_dir={tmp_path}"])
    stored = yaml.safe_load(config_lib.to_yaml(config_lib.replace(cfg, env=runs.resolved_env(cfg))))
    if drop == "env":
        stored["env"] = {"steering": {"gain": 1}}  # the overrides alone
    elif drop == "scene":
        del stored["env"]["scene"]
    else:
        del stored["reference"]
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(stored))
    message = rf"{path}: no field '{field}': a run folder written by an older version of vian_jax"
    with pytest.raises(ValueError, match=message):
        config_lib.from_yaml(path)
    proc = subprocess.run([sys.executable, "-m", "vian_jax.evaluate", str(tmp_path)], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    last = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 2 and last.startswith(f"[vian_jax] error: {path}: no field '{field}'"), proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and last.endswith("train it again with this version")


def test_env_scene_flat_alone_is_flat_ground_and_the_default_is_the_steps(tmp_path):
    """What the command line composes: no override gives the steps scene with its steps randomized, in the env
    and in the C engine's configuration; `env.scene=flat` alone gives flat ground with the row off, and
    config.yaml records terrain_steps null (it follows the scene, also on evaluation overrides)."""
    import yaml

    from vian_jax.learn import runs, sim2sim, train

    for overrides, scene, row in ((["env.scene=flat"], "flat", False), ([], "steps", True)):
        cfg = config_lib.compose(["gait=horse", *overrides, f"run_dir={tmp_path / scene}"])
        cfg, run_dir, _ = train._prepare_run_dir(cfg)
        run_dir.mkdir()
        (run_dir / "config.yaml").write_text(config_lib.to_yaml(cfg))  # as train.run writes it
        loaded = config_lib.from_yaml(run_dir / "config.yaml")
        env = runs.make_env(loaded, None)
        assert env.config.scene == scene and env.config.randomization.terrain_steps is row
        assert (env.step_geom_ids.size > 0) == row and (env.randomization_fn is not None)
        assert sim2sim.env_config(loaded).randomization.terrain_steps is row
        stored = yaml.safe_load((run_dir / "config.yaml").read_text())["env"]
        assert stored["scene"] == scene and stored["randomization"]["terrain_steps"] is None
        if scene == "steps":  # a steps run evaluated on flat ground: env.scene=flat alone there too
            flat = config_lib.from_yaml(run_dir / "config.yaml", ["env.scene=flat"])
            assert runs.make_env(flat, None).config.randomization.terrain_steps is False


def test_env_overrides_need_no_plus_and_update_reward_weights():
    """`env.a.b=v` works on the command line (no Hydra `+`), and a reward weight keeps the others."""
    from vian_jax import tasks
    from vian_jax.learn import runs

    cfg = config_lib.compose(["task=backflip", "env.reward.reference_clock=plan", "env.reward.scales.rotation=0.5"])
    assert cfg.env == {"reward": {"reference_clock": "plan", "scales": {"rotation": 0.5}}}
    env = runs.make_env(cfg, None, randomize=False)
    scales = env.config.reward.scales
    defaults = tasks.default_config("backflip").reward.scales
    assert scales == {**defaults, "rotation": 0.5} and env.config.reward.reference_clock == "plan"
    assert config_lib.env_overrides(["gait=dog", "env.steering.gain=1", "+env.x=1", "ppo.num_envs=8"]) == [
        "gait=dog", "++env.steering.gain=1", "+env.x=1", "ppo.num_envs=8"]


def test_backflip_smoke_trains_and_evaluates(tmp_path_factory):
    run_dir, out = smoke_run_dir(tmp_path_factory, "backflip"), smoke_run_output(tmp_path_factory, "backflip")
    assert "steps/s" in out
    cfg = config_lib.from_yaml(run_dir / "config.yaml")
    assert cfg.task == "backflip" and cfg.ppo.policy_distribution == "normal"
    results = json.loads((run_dir / "eval.json").read_text())
    assert results["task"] == "backflip"
    for k in ("success_rate", "mean_max_rotation", "mean_angle_consistency"):
        assert k in results and np.isfinite(results[k]), (k, results.get(k))
    assert (run_dir / "policy_export.npz").exists()


def test_two_videos_in_a_process_without_gl(smoke_run, tmp_path):
    """MuJoCo imported without MUJOCO_GL and no display (GLFW fails): every video of the process goes to
    a child process with EGL. A second GLFW attempt after a failed one aborted the process (found
    when experiments/paper_table.py rendered its second run)."""
    run_dir, _ = smoke_run
    script = (
        "import sys; import mujoco\n"
        "from vian_jax import config\n"
        "from vian_jax.learn import runs, video\n"
        "from vian_jax.motion.reference import load_reference\n"
        "run = __import__('pathlib').Path(sys.argv[1])\n"
        "cfg = config.from_yaml(run / 'config.yaml'); ref = load_reference(run / 'reference.npz')\n"
        "env = runs.make_env(cfg, ref)\n"
        "for name in ('a.mp4', 'b.mp4'):\n"
        "    assert video.rollout_video(run, cfg=cfg, env=env, reference=ref, out_name=name) is not None, name\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    env.update(JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", script, str(run_dir)], capture_output=True, text=True, timeout=900, env=env)
    assert proc.returncode == 0, f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    for name in ("a.mp4", "b.mp4"):
        assert (run_dir / name).stat().st_size > 10_000, name


def test_the_terrain_curriculum_grows_the_steps_on_its_schedule(tmp_path):
    """curriculum.enabled: the training envs' steps start at `start` of their heights and reach them at
    `until` of the training (metrics.jsonl's curriculum/terrain_scale); on flat ground it is refused."""
    run_dir = tmp_path / "grow"
    _cli("vian_jax.train", *GAIT_ARGS, "preset=smoke", "video=false", "curriculum.enabled=true", "curriculum.start=0.2",
         "curriculum.until=1.0", f"run_dir={run_dir}")
    rows = [json.loads(l) for l in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["curriculum/terrain_scale"] for r in rows] == pytest.approx([0.2, 0.6])  # epochs 1, 2 of 2
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", "gait=horse", "preset=smoke", "env.scene=flat",
                           "curriculum.enabled=true", f"run_dir={tmp_path / 'flat'}"], capture_output=True, text=True,
                          timeout=900, env=env)
    assert proc.returncode == 2 and "curriculum.enabled=true: the training env has no randomized terrain steps" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "flat").exists(), proc.stderr[-2000:]


def _real_dlc() -> Path:
    shared = Path(os.environ["VIAN_SHARED"]) if os.environ.get("VIAN_SHARED") else Path(__file__).resolve().parents[1].parent / "shared"
    return shared / "data" / "real_dlc"


@pytest.mark.skipif(not _real_dlc().is_dir(), reason="real mouse DLC files (shared/data/real_dlc) not found; set VIAN_SHARED")
def test_a_real_near_side_clip_trains_end_to_end(tmp_path):
    """The real mouse on a beam (DeepLabCut, near-side paws only, in view for part of the video, walking
    right to left): frames chosen automatically, far-side feet inferred, a smoke training and evaluation.
    The reference's summary (period, duty factors, footfall order) comes before the training; its gait
    warning is in that summary, not repeated as a Python warning on stderr."""
    clip = next(_real_dlc().glob("*Mouse17*.csv"))
    run_dir = tmp_path / "mouse"
    proc = _cli("vian_jax.train", f"clip={clip}", "fps=100", "mapping.head=Nose", "mapping.rump='Tail base'",
                "mapping.FL='Front paw tao'", "mapping.RL='Hind paw tao'", "preset=smoke", "video=false",
                f"run_dir={run_dir}")
    out = proc.stdout
    assert "frames used: 248..443" in out and "inferred" in out, out[-3000:]
    start = out.index("compiled the training epoch")
    assert "gait reference" in out[:start] and "period 0.397 s" in out[:start], out[:start]
    assert "duty factor" in out[:start] and "footfall order FR -> RL -> FL -> RR" in out[:start]
    assert "  warning: FL touches down" in out[:start]
    assert "Warning:" not in proc.stderr and "touches down" not in proc.stderr, proc.stderr[-3000:]
    results = json.loads((run_dir / "eval.json").read_text())
    assert results["num_trials"] == 4 and np.isfinite(results["mean_speed"])
    cfg = config_lib.from_yaml(run_dir / "config.yaml")
    assert cfg.fps == 100 and set(cfg.mapping) == {"head", "rump", "FL", "RL"}


#: What jax2onnx 0.12.5 raised on jax 0.11.2 (the GPU machine, 2026-12-24) in every run's export.
_JAX2ONNX_ERROR = "Var.__init__() takes 2 positional arguments but 4 were given"


def test_a_failed_export_or_video_never_fails_the_trained_run(tmp_path):
    """The export and the video raise (the export as jax2onnx did on jax 0.11): the run still ends done
    (exit 0) with its policy, eval.json and timings.json, one line per failed step naming the command
    that writes its files once fixed, the failures recorded; the seed table marks the export; the
    export command then writes policy.onnx."""
    run_dir = tmp_path / "broken_export"
    code = ("import sys\n"
            "from vian_jax.learn import export, video\n"
            f"def broken(*args, **kwargs): raise TypeError({_JAX2ONNX_ERROR!r})\n"
            "def no_gl(*args, **kwargs): raise RuntimeError('no OpenGL context')\n"
            "export.export_deploy, video.rollout_video = broken, no_gl\n"
            "from vian_jax.learn import train\n"
            "train.main(sys.argv[1:])\n")
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run([sys.executable, "-c", code, *GAIT_ARGS, "preset=smoke", f"run_dir={run_dir}"],
                          capture_output=True, text=True, timeout=1200, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert (f"[vian_jax] export failed (TypeError: {_JAX2ONNX_ERROR}); the trained policy and eval.json are kept; once"
            f" fixed, python -m vian_jax.export {run_dir} writes its files; traceback in {run_dir / 'failed_export.txt'}") in lines
    assert any(line.startswith("[vian_jax] video failed (RuntimeError: no OpenGL context)") for line in lines), lines[-8:]
    done = [line for line in lines if line.startswith("[vian_jax] done in ")]
    assert len(done) == 1 and done[0].endswith("(without export, video: see the lines above)"), lines[-8:]
    assert "Traceback" not in proc.stderr and _JAX2ONNX_ERROR in (run_dir / "failed_export.txt").read_text()
    for name in ("eval.json", "policy/params.msgpack", "policy_export.npz", "selection.json"):
        assert (run_dir / name).exists(), name
    assert not (run_dir / "FAILED").exists() and not (run_dir / "policy.onnx").exists()
    timings = json.loads((run_dir / "timings.json").read_text())
    assert timings["failed_steps"] == {"export": f"TypeError: {_JAX2ONNX_ERROR}", "video": "RuntimeError: no OpenGL context"}
    assert timings["versions"]["jax"] == timings["jax"] and timings["versions"]["mujoco-mjx"]
    table = _cli("vian_jax.sweep", str(run_dir)).stdout
    assert "| export failed |" in table and f"seed 0: export failed (TypeError: {_JAX2ONNX_ERROR}); no C-engine evaluation" in table
    out = _cli("vian_jax.export", str(run_dir)).stdout
    assert f"[vian_jax] wrote {run_dir / 'policy.onnx'}" in out and (run_dir / "policy_deploy.json").exists()
    assert "export failed" not in _cli("vian_jax.sweep", str(run_dir)).stdout
