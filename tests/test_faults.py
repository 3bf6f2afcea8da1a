"""Fault injection: what a careless or unlucky user does to a run, and what they must see.

Each case is one `[vian_jax] error: ...` line naming the setting or file (with the valid choices
where there are some), exit code 2, no traceback, and nothing left behind; or, for a damaged
checkpoint, one line naming it and the run going on from the newest checkpoint that verifies.
Nothing here trains: the checkpoints are small payloads saved through the run's own
`Checkpointer`, and every command is refused before it compiles anything.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vian_jax import cli
from vian_jax.learn import checkpoints, ppo, train

ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}


def _save_steps(directory: Path, steps=(1, 2, 3), value=None) -> checkpoints.Checkpointer:
    ck = checkpoints.Checkpointer(directory)
    for step in steps:
        ck.save(step, {"w": np.full((64, 64), step if value is None else value, np.float32), "epoch": np.int64(step)})
    return ck


TEMPLATE = {"w": np.zeros((64, 64), np.float32), "epoch": np.int64(0)}


def _largest_data_file(step_dir: Path) -> Path:
    return max((p for p in step_dir.rglob("*") if p.is_file() and p.parent.name == "d"), key=lambda p: p.stat().st_size)


def _flip_bytes(path: Path, start: int = 16, count: int = 64) -> None:
    data = bytearray(path.read_bytes())
    end = min(len(data), start + count)
    data[start:end] = bytes(b ^ 0xFF for b in data[start:end])
    path.write_bytes(bytes(data))


# ---------------------------------------------------------------------------------------------
# Checkpoints: a manifest of checksums, verified on restore


def test_every_checkpoint_carries_a_manifest_of_its_files(tmp_path):
    ck = _save_steps(tmp_path / "checkpoints", steps=(1,))
    step_dir = ck.step_directory(1)
    manifest = json.loads((step_dir / checkpoints.MANIFEST_FILE).read_text())
    files = sorted(str(p.relative_to(step_dir)) for p in step_dir.rglob("*") if p.is_file()
                   and p.name != checkpoints.MANIFEST_FILE)
    assert sorted(manifest["files"]) == files and len(files) > 3
    some = files[0]
    assert manifest["files"][some]["sha256"] == checkpoints.file_digest(step_dir / some)
    checkpoints.verify_manifest(step_dir)  # passes on what was just written


def test_flipped_bytes_in_the_newest_checkpoint_are_named_set_aside_and_the_run_goes_on(tmp_path):
    """Before: the flipped file restored silently (a leaf of 2.1e38 in a real run), and the run trained on it."""
    _save_steps(tmp_path / "checkpoints")
    newest = tmp_path / "checkpoints" / "3"
    flipped = _largest_data_file(newest)
    _flip_bytes(flipped)
    lines = []
    step, payload = checkpoints.Checkpointer(tmp_path / "checkpoints").restore_latest(TEMPLATE, log=lines.append)
    assert step == 2 and float(payload["w"][0, 0]) == 2.0 and int(payload["epoch"]) == 2
    moved = tmp_path / "checkpoints_skipped" / "3"
    assert len(lines) == 1, lines
    assert f"checkpoint {newest} skipped: {flipped}: its SHA-256 differs" in lines[0] and f"moved to {moved}" in lines[0]
    assert moved.is_dir() and not newest.exists()


def test_a_checkpoint_without_its_manifest_is_incomplete(tmp_path):
    """A process stopped between orbax's rename and the manifest: that step is not trusted."""
    _save_steps(tmp_path / "checkpoints")
    (tmp_path / "checkpoints" / "3" / checkpoints.MANIFEST_FILE).unlink()
    lines = []
    step, _ = checkpoints.Checkpointer(tmp_path / "checkpoints").restore_latest(TEMPLATE, log=lines.append)
    assert step == 2 and len(lines) == 1 and f"{checkpoints.MANIFEST_FILE}: missing" in lines[0], lines


@pytest.mark.parametrize("damage", ["data cut in half", "empty _METADATA"])
def test_what_orbax_itself_notices_is_named_too_with_or_without_a_manifest(tmp_path, damage):
    """A cut-short file and an empty metadata file were set aside correctly before manifests: they still are,
    and without the manifest orbax's own failure is named as before."""
    for manifest in (True, False):
        folder = tmp_path / str(manifest) / "checkpoints"
        _save_steps(folder, steps=(1, 2))
        newest = folder / "2"
        if not manifest:
            for step in (1, 2):
                (folder / str(step) / checkpoints.MANIFEST_FILE).unlink()
        if damage == "data cut in half":  # every file of default/d/ (orbax does not read them all)
            for target in sorted((newest / "default" / "d").iterdir()):
                target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])
        else:
            target = newest / "default" / "_METADATA"
            target.write_text("")
        lines = []
        step, _ = checkpoints.Checkpointer(folder).restore_latest(TEMPLATE, log=lines.append)
        skipped = [line for line in lines if "skipped" in line]
        assert step == 1 and len(skipped) == 1 and f"{newest} skipped: {newest}/default/" in skipped[0], lines


@pytest.mark.parametrize("damage", ["removed file", "added file", "manifest not JSON"])
def test_other_mismatches_with_the_manifest_are_named(tmp_path, damage):
    _save_steps(tmp_path / "checkpoints", steps=(1, 2))
    newest = tmp_path / "checkpoints" / "2"
    if damage == "removed file":
        target = _largest_data_file(newest)
        target.unlink()
        expected = f"{target}: missing (listed in {checkpoints.MANIFEST_FILE})"
    elif damage == "added file":
        target = newest / "default" / "stray.bin"
        target.write_bytes(b"x")
        expected = f"{target}: not in {checkpoints.MANIFEST_FILE}"
    else:
        (newest / checkpoints.MANIFEST_FILE).write_text("{")
        expected = f"{newest / checkpoints.MANIFEST_FILE}: not a readable manifest"
    lines = []
    step, _ = checkpoints.Checkpointer(tmp_path / "checkpoints").restore_latest(TEMPLATE, log=lines.append)
    assert step == 1 and len(lines) == 1 and expected in lines[0], lines


def test_a_checkpoint_holding_non_finite_values_is_not_restored(tmp_path):
    ck = _save_steps(tmp_path / "checkpoints", steps=(1,))
    ck.save(2, {"w": np.full((64, 64), np.nan, np.float32), "epoch": np.int64(2)})  # checksums match: the values are bad
    lines = []
    step, payload = checkpoints.Checkpointer(tmp_path / "checkpoints").restore_latest(TEMPLATE, log=lines.append)
    assert step == 1 and np.isfinite(payload["w"]).all()
    assert len(lines) == 1 and "restored ['w'] holds non-finite values" in lines[0], lines


def test_when_no_checkpoint_verifies_nothing_is_moved_and_each_is_named(tmp_path):
    _save_steps(tmp_path / "checkpoints", steps=(1, 2))
    for step in (1, 2):
        _flip_bytes(_largest_data_file(tmp_path / "checkpoints" / str(step)))
    with pytest.raises(checkpoints.CheckpointError, match=r"no checkpoint in .* restores: step 2: .*SHA-256 differs.*; step 1: "):
        checkpoints.Checkpointer(tmp_path / "checkpoints").restore_latest(TEMPLATE)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir() if p.name.isdigit()) == ["1", "2"]
    assert not (tmp_path / "checkpoints_skipped").exists()


def test_checkpoints_written_before_manifests_restore_unverified_with_a_line(tmp_path):
    _save_steps(tmp_path / "checkpoints", steps=(1, 2))
    for step in (1, 2):
        (tmp_path / "checkpoints" / str(step) / checkpoints.MANIFEST_FILE).unlink()
    lines = []
    ck = checkpoints.Checkpointer(tmp_path / "checkpoints")
    step, _ = ck.restore_latest(TEMPLATE, log=lines.append)
    assert step == 2 and len(lines) == 1 and "carry no checksums" in lines[0], lines
    assert ck.newest_verified_step() == 2


def test_the_divergence_error_names_a_checkpoint_that_verifies_and_advice_resume_accepts(tmp_path):
    """Before: it named the newest checkpoint (the corrupt one) and advised a new learning rate, which
    `resume=` refuses."""
    run_dir = tmp_path / "run"
    ck = _save_steps(run_dir / "checkpoints")
    _flip_bytes(_largest_data_file(ck.step_directory(3)))
    nan_state = ppo.TrainingState(optimizer_state=(), params={"w": np.full(3, np.nan, np.float32)},
                                  normalizer_params={"mean": np.zeros(3, np.float32)})
    lay = ppo.layout(ppo.PPOConfig(num_envs=4, batch_size=4, num_minibatches=1, unroll_length=2, num_timesteps=8,
                                   num_epochs=1), 1)
    with pytest.raises(ppo.TrainingDivergedError) as err:
        ppo._check_finite(nan_state, ck, epoch=3, env_steps=3, lay=lay)
    text = str(err.value)
    assert f"the last good checkpoint (its checksums verify) is {ck.step_directory(2)}" in text, text
    assert f"resume={run_dir} continues from it" in text and "resume= cannot change it" in text, text
    assert "Lower ppo.learning_rate" not in text


# ---------------------------------------------------------------------------------------------
# The train command line: one line, exit code 2, nothing left behind


def _train_cli(args: list[str], cwd: Path, capfd) -> tuple[int, str]:
    """`python -m vian_jax.train ARGS` in this process (with the command's own entry point), from `cwd`."""
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with pytest.raises(SystemExit) as exit_info:
            train.main(args)
    finally:
        os.chdir(old)
    out, err = capfd.readouterr()
    return exit_info.value.code, out + err


def _one_error_line(code: int, text: str, *expected: str) -> str:
    assert code == cli.ERROR_EXIT, (code, text[-3000:])
    assert "Traceback" not in text and "HYDRA_FULL_ERROR" not in text, text[-3000:]
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("Failed to import")]
    assert len(lines) == 1 and lines[0].startswith("[vian_jax] error: "), text[-3000:]
    for part in expected:
        assert part in lines[0], (part, lines[0])
    return lines[0]


@pytest.mark.parametrize("override, expected", [
    ("ppo.foo=1", ["ppo.foo=1: ppo has no field 'foo'", "learning_rate", "--help lists every field"]),
    ("ppo.num_env=64", ["ppo.num_env=64: ppo has no field 'num_env'; did you mean ppo.num_envs?"]),
    ("+ppo.num_env=64", ["+ppo.num_env=64: ppo has no field 'num_env'; did you mean ppo.num_envs?", "'+' adds no new fields"]),
    ("ppo.learning_rate=abc", ["ppo.learning_rate=abc: expected a number (ppo.learning_rate is 0.001 by default)"]),
    ("gait=zebra", ["gait=zebra: no such gait; expected one of dog, horse"]),
    ("preset=fast", ["preset=fast: no such preset; expected one of default, smoke"]),
    ("task=walk", ["task=walk: no such task; expected one of backflip, gait"]),
    ("seed=abc", ["seed=abc: expected a whole number (seed is 0 by default)"]),
    ("ppo.num_timesteps=1e30", ["ppo.num_timesteps=1e30: expected a whole number written in digits"]),
    ("video=maybe", ["video=maybe: expected true or false"]),
    ("ppo.learning_rate=[1", ["ppo.learning_rate=[1: not a valid override"]),
    ("ppo.policy_distribution=beta", ["ppo.policy_distribution='beta': expected tanh_normal or normal"]),
    ("likelihood_cutoff=5", ["likelihood_cutoff=5.0: expected a likelihood in [0, 1]"]),
    ("env.sim_dt=0", ["env.sim_dt: expected a time step > 0 [s], got 0"]),
    ("env.foo=1", ["foo"]),
    ("run_dir=/proc/x", ["run_dir=/proc/x: cannot make this folder"]),
    ("run_dir=AFILE", ["a file, not a folder"]),
    ("resume=NOWHERE", ["no such folder"]),
    # (these were one line before too: kept so)
    ("fps=-30", ["fps=-30.0: expected a frame rate > 0"]),
    ("ppo.num_envs=0", ["ppo.num_envs=0: expected a number > 0"]),
    ("ppo.num_envs=7", ["must be a multiple of ppo.num_envs=7: e.g. ppo.num_envs="]),
    ("reference.index=foo", ["reference.index='foo': expected one of ('cycle', 'time')"]),
    # counts that go into int32 arrays and loop counters: refused before they overflow at compile
    ("ppo.episode_length=99999999999", ["ppo.episode_length=99999999999: expected at most 2147483647"]),
    ("ppo.num_minibatches=2147483648", ["ppo.num_minibatches=2147483648: expected at most 2147483647"]),
    ("ppo.num_timesteps=1099511627265", ["ppo.num_timesteps=1099511627265:", "2147483648 training steps per epoch",
                                         "expected at most 1099511627264 (or more ppo.num_epochs)"]),
    ("mapping.hed=nose", ["mapping: unknown roles ['hed']"]),
    # the evaluation's fields are the task's protocol's (Task.eval_class)
    ("eval.num_trails=3", ["eval.num_trails: no such field of task=gait's evaluation (GaitEvalConfig)",
                           "did you mean eval.num_trials?"]),
    ("eval.seed=abc", ["eval.seed='abc':", "could not be converted to Integer"]),
    ("eval.num_trials=0", ["eval.num_trials=0: expected a number > 0"]),
    ("eval.distance=-1", ["eval.distance=-1.0: expected a length > 0 [m]"]),
    ("eval.target=1.5", ["eval.target=1.5: expected a success rate in (0, 1]"]),
    ("task=backflip eval.distance=3", ["eval.distance: no such field of task=backflip's evaluation (EvalConfig)",
                                       "expected one of num_trials, randomize, deterministic, seed, time_limit"]),
    ("clip=NOWHERE/walk.csv", ["walk.csv': no such file, and not a built-in clip"]),
])
def test_bad_settings_are_one_line_exit_2_and_leave_nothing(tmp_path, capfd, override, expected):
    (tmp_path / "afile").write_text("")
    override = override.replace("AFILE", str(tmp_path / "afile")).replace("NOWHERE", str(tmp_path / "nowhere"))
    before = sorted(tmp_path.rglob("*"))
    code, text = _train_cli(["preset=smoke", *override.split(" ")], tmp_path, capfd)
    _one_error_line(code, text, *expected)
    assert sorted(tmp_path.rglob("*")) == before  # no run folder, no outputs/, nothing half written


def test_a_typo_added_with_plus_does_not_start_a_run(tmp_path):
    """Before: Hydra advised +ppo.num_env=64, which then trained with the typo ignored. As a real process."""
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", "preset=smoke", "+ppo.num_env=64",
                           f"run_dir={tmp_path / 'run'}"], capture_output=True, text=True, timeout=300, env=ENV, cwd=tmp_path)
    _one_error_line(proc.returncode, proc.stdout + proc.stderr, "did you mean ppo.num_envs?")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# A user's clip and the reference command line (python -m vian_jax.reference)


def _horse_csv(tmp_path: Path, edit=None) -> Path:
    """The built-in horse clip as a user's CSV (its sidecar beside it); `edit(rows)` changes the data rows
    (lists of cells; rows[0] is frame 0)."""
    from vian_jax import examples

    src = examples.example_path("horse_walk")
    lines = src.read_text().splitlines()
    head, rows = lines[:3], [line.split(",") for line in lines[3:]]
    if edit is not None:
        edit(rows)
    out = tmp_path / "walk.csv"
    out.write_text("\n".join(head + [",".join(r) for r in rows]) + "\n")
    out.with_suffix(".json").write_text(src.with_suffix(".json").read_text())
    return out


def _column(path: Path, part: str, coord: str) -> int:
    parts, coords = (line.split(",") for line in path.read_text().splitlines()[1:3])
    return next(i for i, (p, c) in enumerate(zip(parts, coords)) if p == part and c == coord)


def test_a_huge_coordinate_is_named_by_part_and_frame_and_read_as_missing(tmp_path, capfd):
    """Before: overflow warnings, then "too few peaks ... expected at least 3 cycles", the outlier unnamed."""
    from vian_jax.motion import reference as R, reference_cli
    from vian_jax.motion.keypoints import load_keypoints

    plain = _horse_csv(tmp_path)
    col = _column(plain, "front_right_foot", "x")

    def huge(rows):
        rows[57][col] = "1e300"

    clip = _horse_csv(tmp_path, huge)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow anywhere
        kp = load_keypoints(clip)
    assert [str(o) for o in kp.outliers] == ["FR (front_right_foot) frame 57 (x=1e+300, y=%.4g)" % kp.outliers[0].y]
    assert kp.interpolated[57, 2] and np.isfinite(kp.xy[57, 2]).all()  # a one-frame gap, filled
    out = tmp_path / "ref.npz"
    assert reference_cli.main([str(clip), "--out", str(out)]) == 0, capfd.readouterr().err
    text = capfd.readouterr()
    assert "implausible coordinates read as missing (1): FR (front_right_foot) frame 57" in text.out
    assert "overflow" not in text.err and "RuntimeWarning" not in text.err, text.err
    assert float(R.load_reference(out).period) > 0


def test_a_likelihood_outside_0_1_is_named(tmp_path):
    from vian_jax.motion.keypoints import KeypointsError, load_keypoints

    clip_plain = _horse_csv(tmp_path)
    col = _column(clip_plain, "rear_left_foot", "likelihood")

    def five(rows):
        rows[12][col] = "5.0"

    with pytest.raises(KeypointsError, match=r"likelihood 5 of RL \(rear_left_foot\) at frame 12 is outside \[0, 1\]"):
        load_keypoints(_horse_csv(tmp_path, five))


def _reference_error(capfd, argv) -> str:
    from vian_jax.motion import reference_cli

    rc = reference_cli.main(argv)
    out, err = capfd.readouterr()
    assert rc == cli.ERROR_EXIT and out == "", (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("[vian_jax] error: ") and "Traceback" not in err, err
    assert "HDF5 error back trace" not in err and "HDF5-DIAG" not in err, err
    return lines[0]


@pytest.mark.parametrize("option, expected", [
    (["--grid", "0"], "--grid 0: expected at least 4 samples per cycle"),
    (["--grid", "1", "--aperiodic"], "--grid 1: expected at least 2 samples per clip"),
    (["--likelihood-cutoff", "5"], "--likelihood-cutoff 5: expected a likelihood in [0, 1]"),
    (["--max-gap", "-1"], "--max-gap -1: expected a number of frames >= 0"),
    (["--period", "0"], "--period 0: expected a number > 0"),
])
def test_reference_options_are_checked_before_any_work(tmp_path, capfd, option, expected):
    line = _reference_error(capfd, ["horse_walk", "--out", str(tmp_path / "r.npz"), *option])
    assert expected in line, line
    assert list(tmp_path.iterdir()) == []


def test_reference_out_keeps_the_name_given_or_refuses_it(tmp_path, capfd):
    """Before: --out o/x.txt wrote o/x.txt.npz."""
    line = _reference_error(capfd, ["horse_walk", "--out", str(tmp_path / "o" / "x.txt")])
    assert f"--out {tmp_path / 'o' / 'x.txt'}: expected a .npz file name" in line and "x.npz" in line, line
    assert list(tmp_path.iterdir()) == []


def test_a_truncated_h5_says_it_is_cut_short(tmp_path, capfd):
    """Before: "cannot read as a DeepLabCut HDF5 file: HDF5 error back trace"."""
    pd = pytest.importorskip("pandas")
    pytest.importorskip("tables")
    from vian_jax import examples
    from vian_jax.motion.keypoints import read_dlc

    table = read_dlc(examples.example_path("horse_walk"))
    cols = pd.MultiIndex.from_tuples([("DLC", *c[1:]) for c in table.columns], names=["scorer", "bodyparts", "coords"])
    h5 = tmp_path / "walkDLC_resnet50.h5"
    pd.DataFrame(table.values, columns=cols).to_hdf(h5, key="df_with_missing", mode="w")
    size = h5.stat().st_size
    h5.write_bytes(h5.read_bytes()[: size // 2])
    line = _reference_error(capfd, [str(h5), "--fps", "30", "--out", str(tmp_path / "r.npz")])
    assert f"{h5}: cannot read as a DeepLabCut HDF5 file: the file is cut short ({size // 2} of its {size} bytes" in line, line


# ---------------------------------------------------------------------------------------------
# Optional extras


def test_export_without_the_deploy_extra_gives_the_install_line(tmp_path, monkeypatch, capfd):
    """Before: a bare import traceback. (sys.modules[name] = None is how Python itself marks a module
    that cannot be imported: the import raises ModuleNotFoundError naming it.)"""
    from vian_jax.learn import export

    (tmp_path / "config.yaml").write_text("")  # a run folder, for the argument check; nothing of it is read
    monkeypatch.setitem(sys.modules, "onnx", None)
    with pytest.raises(SystemExit) as exit_info:
        export.main([str(tmp_path)])
    out, err = capfd.readouterr()
    line = _one_error_line(exit_info.value.code, out + err, "onnx", "pip install -e '.[deploy]'")
    assert "the deploy extra" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.yaml"]


def test_every_extra_named_in_the_hints_is_in_pyproject():
    import tomllib

    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    extras = pyproject["project"]["optional-dependencies"]
    for extra, modules in cli.EXTRAS.items():
        assert extra in extras, extra
        assert cli.install_hint(ModuleNotFoundError(f"No module named {modules[0]!r}", name=modules[0])).endswith(
            f"pip install -e '.[{extra}]' (or pip install 'vian_jax[{extra}]')")
    assert cli.install_hint(ModuleNotFoundError("No module named 'numpyy'", name="numpyy")) == ""


# ---------------------------------------------------------------------------------------------
# Messages a first run reads


def test_a_complete_mapping_guess_asks_to_replace_nothing():
    from vian_jax.motion.keypoints import mapping_overrides

    full = {"head": "poll", "rump": "croup", "FR": "RF", "FL": "LF", "RR": "RH", "RL": "LH"}
    assert "replace each" not in mapping_overrides(full)
    partial = mapping_overrides({k: v for k, v in full.items() if k != "RL"})
    assert "(replace each ?)" in partial and "mapping.RL=?" in partial


def test_the_smoke_note_lists_the_video_only_when_one_was_made():
    from vian_jax import config as config_lib

    with_video = cli.smoke_note(config_lib.compose(["preset=smoke"]))
    without = cli.smoke_note(config_lib.compose(["preset=smoke", "video=false"]))
    assert "trials, video)" in with_video and "video" not in without.split("It cannot")[0]


def test_the_results_table_stays_aligned_for_a_long_clip_name():
    from vian_jax.learn import evaluate

    results = {"task": "gait", "variant": "rl_folded", "clip": "videos/walk1DLC_resnet50_horsesJan1shuffle1_100000.h5",
               "success_rate": 1.0, "mean_speed": 0.5, "mean_stamp_consistency": 0.9,
               "mean_movement_consistency": 0.95, "num_trials": 20}
    head, row = evaluate.format_table(results).splitlines()
    assert len(head) == len(row)
    for name in ("success", "trials"):
        end = head.index(name) + len(name)
        assert row[end - 1] != " " and (end == len(row) or row[end] == " "), (head, row)  # right-aligned under it


def test_a_labelled_data_clip_names_its_run_folder_after_the_video():
    from vian_jax import config as config_lib

    assert config_lib.clip_stem("proj/labeled-data/walk1/CollectedData_anna.csv") == "walk1"
    assert config_lib.clip_stem("videos/walk1DLC_resnet50.h5") == "walk1DLC_resnet50"
    assert config_lib.clip_stem("horse_walk") == "horse_walk"


def test_a_run_folder_recording_a_field_its_task_has_not_is_refused_by_file_and_field(tmp_path):
    """config.yaml of a backflip run from before the tasks owned their evaluation recorded the gait's
    eval.distance and eval.corridor: loading it names the file and the field, and drops nothing."""
    from vian_jax import config as config_lib
    from vian_jax.learn import runs

    text = config_lib.to_yaml(runs.prepare(config_lib.compose(["task=backflip"])))
    (tmp_path / "config.yaml").write_text(text.replace("eval:\n", "eval:\n  distance: 10.0\n  corridor: 1.0\n", 1))
    with pytest.raises(ValueError, match=rf"^{tmp_path}/config.yaml: eval.distance: no such field of task=backflip's"
                                         r" evaluation \(EvalConfig\); expected one of num_trials, "):
        runs.load_config(tmp_path)
    (tmp_path / "config.yaml").write_text(text)
    assert runs.load_config(tmp_path, ["eval.seed=5"]).eval.seed == 5


def test_a_ctrl_c_that_lands_in_a_garbage_collector_callback_still_stops_the_command():
    """JAX frees device buffers from a gc callback (`_xla_gc_callback`); a SIGINT handled while it runs
    raises KeyboardInterrupt there, where Python prints "Exception ignored in" and drops it: a sweep's
    job Ctrl-C'd while compiling trained on. Under `cli.cli_errors` the interrupt is delivered again."""
    script = """
import gc, signal, time
from vian_jax import cli

def like_xla_gc_callback(phase, info):
    if phase == "stop" and not fired:
        fired.append(1)
        signal.raise_signal(signal.SIGINT)  # handled here: KeyboardInterrupt inside the callback
        sum(range(10))

fired = []
gc.callbacks.append(like_xla_gc_callback)
with cli.cli_errors():
    gc.collect()
    for _ in range(100):
        time.sleep(0.05)
    print("trained on")
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, (proc.stdout, proc.stderr)
    assert "trained on" not in proc.stdout and "Exception ignored" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith("[vian_jax] interrupted"), proc.stderr
# ---------------------------------------------------------------------------------------------
# A run folder's manifest, results that cannot be mislabelled, nothing replaced unasked (the
# commands on damaged copies of a trained run: tests/test_run_files.py)


def test_a_run_folders_manifest_names_the_file_that_changed_and_keeps_its_other_entries(tmp_path):
    from vian_jax.learn import runs

    (tmp_path / "config.yaml").write_text("seed: 0\n")
    (tmp_path / "reference.npz").write_bytes(b"\x00" * 64)
    assert runs.record_files(tmp_path, "config.yaml") is None  # a folder that predates the manifest gets none
    runs.record_files(tmp_path, "config.yaml", create=True)
    runs.record_files(tmp_path, "reference.npz")
    (tmp_path / "eval.json").write_text("{}")  # what the commands add is not the manifest's business
    assert runs.verify_files(tmp_path, "config.yaml", "reference.npz") is True
    _flip_bytes(tmp_path / "reference.npz", start=8, count=4)
    with pytest.raises(runs.RunFileDamaged, match=rf"^{tmp_path}/reference.npz: its SHA-256 differs from the one saved in"):
        runs.verify_files(tmp_path, "config.yaml", "reference.npz")
    with pytest.raises(runs.RunFileDamaged, match=rf"^{tmp_path}/policy/params.msgpack: not in {tmp_path}/vian_manifest.json"):
        runs.verify_files(tmp_path, "policy/params.msgpack")


def test_a_folder_without_a_manifest_is_used_unverified_with_a_note(tmp_path, capsys):
    from vian_jax.learn import runs

    (tmp_path / "config.yaml").write_text("seed: 0\n")
    assert runs.verify_files(tmp_path, "config.yaml") is False and capsys.readouterr().out == ""
    assert runs.verify_files(tmp_path, "config.yaml", note=True) is False
    assert capsys.readouterr().out.count("predates the run folder's manifest (vian_manifest.json)") == 1


def test_a_failed_results_write_leaves_the_old_file_and_no_temporary_one(tmp_path, monkeypatch):
    """A full disk during eval.json's write: the old file stays whole (before: a `.eval.json.tmp` was left)."""
    from vian_jax.learn import rundir

    path = tmp_path / "eval.json"
    path.write_text("old results")
    real = Path.write_text

    def full_disk(self, text, *args, **kwargs):
        real(self, text[:3], *args, **kwargs)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full_disk)
    with pytest.raises(OSError, match="No space left"):
        rundir.write_text_atomic(path, "new results")
    monkeypatch.undo()
    assert path.read_text() == "old results" and sorted(p.name for p in tmp_path.iterdir()) == ["eval.json"]


def test_results_go_beside_a_file_that_exists_unless_overwrite(tmp_path):
    from vian_jax.learn import runs

    path = tmp_path / "eval.json"
    assert runs.unused_path(path) == path
    path.write_text("{}")
    (tmp_path / "eval.2.json").write_text("{}")
    assert runs.unused_path(path) == tmp_path / "eval.3.json"
    assert runs.unused_path(path, overwrite=True) == path
    assert runs.unused_path(tmp_path / "rollout.mp4") == tmp_path / "rollout.mp4"


def test_evaluation_overrides_may_change_how_not_what_was_trained(tmp_path):
    from vian_jax.learn import runs

    runs.check_eval_overrides(tmp_path, ["eval.seed=5", "env.sim_dt=0.004", "randomize=false", "compilation_cache=null"])
    with pytest.raises(ValueError, match=r"^clip, seed, ppo.policy_hidden: cannot change for an evaluation: the policy in"):
        runs.check_eval_overrides(tmp_path, ["clip=dog_trot", "seed=5", "ppo.policy_hidden=[64,64]", "eval.seed=1"])


@pytest.mark.parametrize("given, expected", [("0", "'0'"), ("-3", "-3"), ("four", "'four'")])
def test_evaluate_trials_must_be_a_positive_integer(tmp_path, capfd, given, expected):
    from vian_jax.learn import evaluate

    (tmp_path / "config.yaml").write_text("")  # a run folder, for the argument check; nothing of it is read
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main([str(tmp_path), "--trials", given])
    last = capfd.readouterr().err.strip().splitlines()[-1]
    assert exit_info.value.code == 2 and "--trials" in last and "expected a positive integer" in last, last


@pytest.mark.parametrize("cut_after, expected", [("  policy_hid", "not a readable configuration at line"),
                                                 ("  num_updates_per_batch:", "ppo.num_updates_per_batch: Incompatible value")])
def test_a_cut_config_yaml_is_one_line_naming_the_file(tmp_path, cut_after, expected):
    """Before: a yaml ScannerError (or omegaconf's ValidationError) over 64 lines."""
    from vian_jax import config as config_lib
    from vian_jax.learn import runs

    text = config_lib.to_yaml(runs.prepare(config_lib.compose(["gait=horse", "preset=smoke"])))
    path = tmp_path / "config.yaml"
    path.write_text(text[:text.index(cut_after) + len(cut_after)])
    with pytest.raises(ValueError) as err:
        config_lib.from_yaml(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and expected in message and "\n" not in message, message
