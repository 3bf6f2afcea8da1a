"""A run folder that vouches for itself, results that cannot be mislabelled, nothing replaced unasked.

Copies of the shared smoke run (tests/smoke_run.py) damaged as a user's disk or editor would: flipped
bytes, NaN weights, an edited or cut config.yaml, another clip's reference.npz. Each damage is one
`[vian_jax] error:` line naming the file, exit code 2, and nothing of the run overwritten; a folder
written before the manifest existed still evaluates, with one line saying it cannot be verified.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from smoke_run import smoke_run_dir

from vian_jax.learn import checkpoints, runs

pytestmark = pytest.mark.slow

ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
#: What a command may write beside the run's files; everything else of a damaged copy must stay as it was.
_KEPT = ("config.yaml", "reference.npz", "policy/params.msgpack", "eval.json", "policy.onnx", "rollout.mp4")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> Path:
    return smoke_run_dir(tmp_path_factory)


def _copy(smoke: Path, tmp_path: Path, manifest: bool = True) -> Path:
    run = tmp_path / "run"
    shutil.copytree(smoke, run, ignore=shutil.ignore_patterns("checkpoints*", "tb", "LOCK"))
    if not manifest:  # as a run folder written before the manifest existed
        (run / checkpoints.MANIFEST_FILE).unlink()
    return run


def _cli(module: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout, env=ENV)


def _one_error_line(proc: subprocess.CompletedProcess, *parts: str) -> str:
    errors = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(errors) == 1 and errors[0].startswith("[vian_jax] error: "), proc.stderr[-3000:]
    for part in parts:
        assert part in errors[0], (part, errors[0])
    return errors[0]


def _snapshot(run: Path) -> dict[str, bytes]:
    return {name: (run / name).read_bytes() for name in _KEPT if (run / name).exists()}


def _flip_bytes(path: Path, start: int = 200, count: int = 16) -> None:
    data = bytearray(path.read_bytes())
    data[start:start + count] = bytes(b ^ 0xFF for b in data[start:start + count])
    path.write_bytes(bytes(data))


def _nan_weights(run: Path) -> None:
    """policy/params.msgpack with every weight NaN (a diverged policy), its tree and sizes unchanged."""
    import flax.serialization

    path = run / "policy" / "params.msgpack"
    state = flax.serialization.msgpack_restore(path.read_bytes())

    def nan(x):
        if isinstance(x, dict):
            return {k: nan(v) for k, v in x.items()}
        x = np.asarray(x)
        return np.full_like(x, np.nan) if np.issubdtype(x.dtype, np.floating) else x

    path.write_bytes(flax.serialization.msgpack_serialize(nan(state)))


def _other_reference(tmp_path: Path) -> Path:
    out = tmp_path / "dog_reference.npz"
    proc = _cli("vian_jax.reference", "dog_trot", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def test_a_trained_run_records_its_files_and_clip_in_a_manifest(smoke):
    record = json.loads((smoke / checkpoints.MANIFEST_FILE).read_text())
    assert set(record["files"]) == {*runs.RUN_FILES, "policy.onnx", "policy_deploy.json"}, record["files"]
    assert record["files"]["reference.npz"]["sha256"] == checkpoints.file_digest(smoke / "reference.npz")
    assert record["sources"]["clip"]["sha256"] == checkpoints.file_digest(runs.clip_path("horse_walk"))
    assert runs.verify_files(smoke, *runs.RUN_FILES, "policy.onnx", "policy_deploy.json") is True


@pytest.mark.parametrize("damage", ["flipped policy", "edited config", "cut config", "replaced reference"])
def test_a_run_file_that_changed_is_one_line_naming_it_and_nothing_is_written(smoke, tmp_path, damage):
    """Before: flipped bytes evaluated to other numbers (exit 0, eval.json replaced); `clip: dog_trot` in
    config.yaml or another clip's reference.npz gave that clip's numbers under the run's label; a cut
    config.yaml was a 64-line yaml traceback."""
    run = _copy(smoke, tmp_path)
    if damage == "flipped policy":
        target = run / "policy" / "params.msgpack"
        _flip_bytes(target)
    elif damage == "edited config":
        target = run / "config.yaml"
        target.write_text(target.read_text().replace("clip: horse_walk", "clip: dog_trot"))
    elif damage == "cut config":
        target = run / "config.yaml"
        target.write_text(target.read_text()[:1500])
    else:
        target = run / "reference.npz"
        shutil.copy(_other_reference(tmp_path), target)
    before = _snapshot(run)
    expected = "SHA-256 differs" if damage == "flipped policy" else "when saved (cut short or changed)"  # (same size, or not)
    _one_error_line(_cli("vian_jax.evaluate", str(run)), f"{target}: ", expected)
    _one_error_line(_cli("vian_jax.export", str(run)), f"{target}: ", expected)
    assert _snapshot(run) == before and not list(run.glob("eval.*.json"))


def test_nan_weights_are_refused_by_evaluate_and_export(smoke, tmp_path):
    """Before: evaluate gave plausible numbers (exit 0) and export replaced a good policy.onnx by one that
    outputs NaN. A diverged run writes such a file itself, so the manifest vouches for it: the values are checked."""
    run = _copy(smoke, tmp_path)
    _nan_weights(run)
    runs.record_files(run, *runs.POLICY_FILES)  # as the training that diverged would have recorded it
    before = _snapshot(run)
    params = run / "policy" / "params.msgpack"
    _one_error_line(_cli("vian_jax.evaluate", str(run)), f"{params}: ", "non-finite values", "expected finite weights")
    _one_error_line(_cli("vian_jax.export", str(run)), f"{params}: ", "non-finite values")
    assert _snapshot(run) == before


def test_a_policy_of_other_network_sizes_is_one_line_naming_the_parameter(smoke, tmp_path):
    """Before: `policy_hidden` changed in config.yaml ended in flax's ScopeParamShapeError. Without a manifest
    (a folder of an earlier version) the shapes are still checked."""
    run = _copy(smoke, tmp_path, manifest=False)
    path = run / "config.yaml"
    path.write_text(path.read_text().replace("  policy_hidden:\n  - 32\n  - 32", "  policy_hidden:\n  - 64\n  - 64"))
    proc = _cli("vian_jax.evaluate", str(run))
    _one_error_line(proc, f"{run / 'policy' / 'params.msgpack'}: the policy network's", "has shape (32,)", "expects (64,)")
    assert proc.stdout.count("predates the run folder's manifest") == 1


def test_a_cut_config_of_an_older_folder_is_one_line(smoke, tmp_path):
    run = _copy(smoke, tmp_path, manifest=False)
    path = run / "config.yaml"
    path.write_text(path.read_text()[:1500])
    _one_error_line(_cli("vian_jax.evaluate", str(run)), f"{path}: not a readable configuration at line")


@pytest.mark.parametrize("override", ["clip=dog_trot", "variant=rl", "seed=5", "ppo.policy_hidden=[64,64]"])
def test_an_override_of_what_the_policy_was_trained_on_is_refused(smoke, tmp_path, override):
    """Before: the horse's policy evaluated under the other label, in a new eval file."""
    run = _copy(smoke, tmp_path)
    before = sorted(p.name for p in run.glob("eval*.json"))  # (other tests' evaluations of the shared run may be there)
    proc = _cli("vian_jax.evaluate", str(run), override)
    _one_error_line(proc, f"{override.split('=')[0]}: cannot change for an evaluation", "eval.*, env.*")
    assert sorted(p.name for p in run.glob("eval*.json")) == before  # nothing written


@pytest.mark.parametrize("trials", ["0", "-3", "four"])
def test_trials_must_be_a_positive_integer(smoke, tmp_path, trials):
    """Before: --trials 0 ran 4 trials and --trials -3 ended in an MLIRError."""
    proc = _cli("vian_jax.evaluate", str(_copy(smoke, tmp_path)), "--trials", trials)
    assert proc.returncode == 2 and "expected a positive integer" in proc.stderr.splitlines()[-1], proc.stderr


def test_evaluate_keeps_eval_json_says_how_many_trials_and_records_its_files(smoke, tmp_path):
    """Before: a second `evaluate RUN` replaced eval.json without a word and ran the smoke run's 4 trials
    where the README said 20."""
    run = _copy(smoke, tmp_path)
    own = (run / "eval.json").read_bytes()
    out = _cli("vian_jax.evaluate", str(run))
    assert out.returncode == 0, out.stderr[-3000:]
    assert (run / "eval.json").read_bytes() == own
    assert f"{run / 'eval.json'} is kept (pass --overwrite to replace it): results go to {run / 'eval.2.json'}" in out.stdout
    assert f"4 trials: the run's eval.num_trials in {run / 'config.yaml'}; the task's default is 20" in out.stdout
    results = json.loads((run / "eval.2.json").read_text())
    manifest = json.loads((run / checkpoints.MANIFEST_FILE).read_text())["files"]
    assert results["files"] == {name: manifest[name]["sha256"] for name in runs.RUN_FILES}
    assert results["num_trials"] == 4
    again = _cli("vian_jax.evaluate", str(run), "--overwrite", "--trials", "2")
    assert again.returncode == 0 and "2 trials (--trials)" in again.stdout, again.stderr[-3000:]
    assert json.loads((run / "eval.json").read_text())["num_trials"] == 2 and not (run / "eval.3.json").exists()


def test_a_folder_that_predates_the_manifest_still_evaluates_with_one_line(smoke, tmp_path):
    run = _copy(smoke, tmp_path, manifest=False)
    out = _cli("vian_jax.evaluate", str(run))
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.count(f"{run} predates the run folder's manifest ({checkpoints.MANIFEST_FILE})") == 1
    assert (run / "eval.2.json").exists() and not (run / checkpoints.MANIFEST_FILE).exists()


def _frames(path: Path) -> np.ndarray:
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame.astype(np.int16))
    cap.release()
    return np.stack(frames)


def test_video_renders_beside_the_old_one_and_shows_the_training_videos_frames(smoke, tmp_path):
    """Before: `video RUN` replaced rollout.mp4 without a word, and its frames differed from the training's
    (a mean pixel difference growing from 0.5 to 7: training rendered its randomized env, each episode with
    its own latency and push, the re-render an unrandomized one)."""
    run = _copy(smoke, tmp_path)
    own = (run / "rollout.mp4").read_bytes()
    proc = _cli("vian_jax.video", str(run))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (run / "rollout.mp4").read_bytes() == own and "pass --overwrite to replace it" in proc.stdout
    trained, again = _frames(run / "rollout.mp4"), _frames(run / "rollout.2.mp4")
    assert trained.shape == again.shape
    assert np.abs(trained - again).mean(axis=(1, 2, 3)).max() < 0.5  # (mp4v's encoding noise alone)


def test_video_refuses_a_clip_that_changed_or_is_gone(smoke, tmp_path):
    """Before: after the clip file was edited the rollout was drawn beside the edited clip; after it was
    deleted, a 17-line traceback. A run trained on a user's file records it, as training does."""
    run = _copy(smoke, tmp_path)
    clip = tmp_path / "my_walk.csv"
    shutil.copy(runs.clip_path("horse_walk"), clip)
    shutil.copy(runs.clip_path("horse_walk").with_suffix(".json"), clip.with_suffix(".json"))
    config = run / "config.yaml"
    config.write_text(config.read_text().replace("clip: horse_walk", f"clip: {clip}"))
    runs.record_files(run, "config.yaml")  # as a run trained on my_walk.csv records it
    runs.record_files(run, clip=runs.load_config(run))
    lines = clip.read_text().splitlines(keepends=True)
    clip.write_text("".join(lines[:-20]))
    before = _snapshot(run)
    _one_error_line(_cli("vian_jax.video", str(run)), f"{clip}: the run's clip", "changed since the run was trained")
    clip.unlink()
    _one_error_line(_cli("vian_jax.video", str(run)), f"{clip}: the run's clip", "is gone")
    assert _snapshot(run) == before and not (run / "rollout.2.mp4").exists()
