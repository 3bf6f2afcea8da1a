"""A user's own clip from both command lines: mapping, individual, period, cleaning settings and
path problems (python -m vian_jax.train via vian_jax.config.compose, python -m vian_jax.reference)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vian_jax import config as config_lib, examples
from vian_jax.learn import runs
from vian_jax.motion import reference as R, reference_cli
from vian_jax.motion.keypoints import KeypointsError

#: The built-in horse clip's body parts renamed as a real horse project names them.
RENAMED = {"head": "poll", "rump": "croup", "front_right_foot": "RF_hoof_tip", "front_left_foot": "LF_hoof_tip",
           "rear_right_foot": "RH_hoof_tip", "rear_left_foot": "LH_hoof_tip"}
MAPPING = {"head": "poll", "rump": "croup", "FR": "RF_hoof_tip", "FL": "LF_hoof_tip", "RR": "RH_hoof_tip",
           "RL": "LH_hoof_tip"}
HYDRA_MAPPING = [f"mapping.{r}={p}" for r, p in MAPPING.items()]


@pytest.fixture()
def renamed_clip(tmp_path) -> Path:
    """horse_walk with the body parts of a real horse project (its JSON sidecar copied beside it)."""
    src = examples.example_path("horse_walk")
    lines = src.read_text().splitlines()
    lines[1] = ",".join(RENAMED.get(c, c) for c in lines[1].split(","))
    out = tmp_path / "walk" / "horseDLC_resnet50.csv"
    out.parent.mkdir()
    out.write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(src.with_suffix(".json").read_text())
    return out


def test_hydra_mapping_and_clip_settings_reach_the_reference_and_config_yaml(renamed_clip, tmp_path):
    cfg = config_lib.compose(
        [f"clip={renamed_clip}", *HYDRA_MAPPING, "period=1.05", "likelihood_cutoff=0.5", "max_gap=4",
         "image_height=800", "skip_bad_rows=true", f"run_dir={tmp_path / 'run'}"]
    )
    assert cfg.mapping == MAPPING and cfg.period == 1.05 and cfg.skip_bad_rows is True
    kp = runs.load_clip(cfg)
    assert kp.mapping == MAPPING and kp.likelihood_cutoff == 0.5 and kp.max_gap == 4 and kp.y_flip_ref == 800
    ref = runs.build_reference(cfg)
    assert float(ref.period) == pytest.approx(1.05, rel=1e-6)
    # Recorded in config.yaml (as train writes it: the env's every field), so resume / evaluate rebuild the same reference.
    path = tmp_path / "config.yaml"
    recorded = runs.prepare(cfg)
    path.write_text(config_lib.to_yaml(recorded))
    assert runs.load_config(tmp_path) == recorded


def test_hydra_mapping_file_name_and_dict_syntax(tmp_path):
    f = tmp_path / "horse_mapping.yaml"
    f.write_text("".join(f"{r}: {p}\n" for r, p in MAPPING.items()))
    assert config_lib.compose([f"mapping={f}"]).mapping == MAPPING
    assert config_lib.compose(["mapping=horse10"]).mapping == "horse10"
    inline = "{" + ",".join(f"{r}:{p}" for r, p in MAPPING.items()) + "}"
    assert config_lib.compose([f"mapping={inline}", "individual=horse2"]).individual == "horse2"
    with pytest.raises(KeypointsError, match=r"mapping=.*absent\.yaml: no such mapping file"):
        config_lib.compose([f"mapping={tmp_path / 'absent.yaml'}"])
    with pytest.raises(KeypointsError, match=r"mapping: unknown roles \['hed'\]"):
        config_lib.compose(["mapping.hed=nose"])


def test_hydra_guess_from_the_error_pastes_back(renamed_clip):
    with pytest.raises(KeypointsError) as e:
        runs.load_clip(config_lib.compose([f"clip={renamed_clip}"]))
    guess = str(e.value).split("python -m vian_jax.train: ")[1].split(";")[0].split()
    assert guess == HYDRA_MAPPING
    assert runs.load_clip(config_lib.compose([f"clip={renamed_clip}", *guess])).mapping == MAPPING


def test_reference_cli_mapping_pairs_and_settings(renamed_clip, tmp_path, capsys):
    out = tmp_path / "ref.npz"
    argv = [str(renamed_clip), "--mapping", ",".join(f"{r}={p}" for r, p in MAPPING.items()), "--out", str(out),
            "--likelihood-cutoff", "0.5", "--max-gap", "4", "--image-height", "800", "--skip-bad-rows"]
    assert reference_cli.main(argv) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "mapping custom" in text and "likelihood cutoff 0.5" in text and "gaps <= 4 frames" in text
    assert "duty factor" in text and float(R.load_reference(out).period) == pytest.approx(1.05, rel=0.03)


def test_reference_cli_mapping_file_and_name(renamed_clip, tmp_path, capsys):
    f = tmp_path / "m.yaml"
    f.write_text("".join(f"{r}: {p}\n" for r, p in MAPPING.items()))
    from vian_jax.motion.keypoints.mapping import parse_mapping

    assert parse_mapping(str(f), "--mapping") == MAPPING
    assert parse_mapping("horse10", "--mapping") == "horse10"
    assert reference_cli.main([str(renamed_clip), "--mapping", "horse10", "--out", str(tmp_path / "r.npz")]) == 2
    assert "missing body part for role 'head'" in capsys.readouterr().err


def _one_line_error(capfd, rc) -> str:
    out, err = capfd.readouterr()
    assert rc != 0 and out == "", out  # nothing was loaded or built
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and "HDF5-DIAG" not in err, err
    return err


@pytest.mark.parametrize(
    "case, match",
    [
        ("out_in_proc", r"--out /proc/x\.npz: cannot write there"),
        ("figures_is_a_file", r"--figures .*notadir: not a directory"),
        ("mapping_file_missing", r"--mapping .*absent\.yaml: no such mapping file"),
        ("clip_missing", r"nothing\.csv: no such file, and not a built-in clip"),
    ],
)
def test_reference_cli_path_problems_before_any_work(tmp_path, capfd, case, match):
    (tmp_path / "notadir").write_text("")
    argv = {
        "out_in_proc": ["horse_walk", "--out", "/proc/x.npz"],
        "figures_is_a_file": ["horse_walk", "--out", str(tmp_path / "r.npz"), "--figures", str(tmp_path / "notadir")],
        "mapping_file_missing": ["horse_walk", "--out", str(tmp_path / "r.npz"), "--mapping", str(tmp_path / "absent.yaml")],
        "clip_missing": [str(tmp_path / "nothing.csv"), "--out", str(tmp_path / "r.npz")],
    }[case]
    err = _one_line_error(capfd, reference_cli.main(argv))
    assert __import__("re").search(match, err), err
    assert not (tmp_path / "r.npz").exists()


def test_reference_cli_bad_files_and_fps_are_one_line(tmp_path, capfd):
    (tmp_path / "x.csv").mkdir()
    err = _one_line_error(capfd, reference_cli.main([str(tmp_path / "x.csv"), "--out", str(tmp_path / "r.npz")]))
    assert "is a directory" in err
    fake = tmp_path / "clip.h5"
    fake.write_text(examples.example_path("horse_walk").read_text())
    err = _one_line_error(capfd, reference_cli.main([str(fake), "--fps", "30", "--out", str(tmp_path / "r.npz")]))
    assert "not an HDF5 file" in err
    err = _one_line_error(capfd, reference_cli.main(["horse_walk", "--fps", "1e-9", "--out", str(tmp_path / "r.npz")]))
    assert "fps 1e-09 (the fps argument) is outside 1 to 1000 Hz" in err


def test_train_cli_missing_clip_is_refused_before_the_run_folder(tmp_path):
    run_dir = tmp_path / "run"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-m", "vian_jax.train", "preset=smoke", f"clip={tmp_path / 'none.csv'}",
                           *HYDRA_MAPPING, f"run_dir={run_dir}"], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "[vian_jax] error: clip=" in proc.stderr and "Traceback" not in proc.stderr
    assert not run_dir.exists()


def test_contact_ground_and_index_from_both_command_lines(tmp_path, capsys):
    """--contact / --ground / --index of the reference CLI and reference.contact of the train CLI
    (recorded in config.yaml). Old code: no such options, no such field."""
    out = tmp_path / "ref.npz"
    argv = ["horse_walk", "--out", str(out), "--contact", "height", "--ground", "image", "--index", "time"]
    assert reference_cli.main(argv) == 0, capsys.readouterr().err
    ref = R.load_reference(out)
    meta = dict(ref.meta)
    assert meta["contact"] == "height" and meta["ground"] == "image" and meta["index"] == "time" and ref.cycles > 1
    assert "cycles in time" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        reference_cli.main(["horse_walk", "--out", str(out), "--contact", "gamma"])
    cfg = config_lib.compose(["reference.contact=height", f"run_dir={tmp_path / 'run'}"])
    assert cfg.reference.contact == "height"
    path = tmp_path / "config.yaml"
    recorded = runs.prepare(cfg)  # as train writes it
    path.write_text(config_lib.to_yaml(recorded))
    assert "contact: height" in path.read_text() and runs.load_config(tmp_path) == recorded
    assert dict(runs.build_reference(cfg).meta)["contact"] == "height"
    assert dict(runs.build_reference(config_lib.compose([])).meta)["contact"] == "speed"
    with pytest.raises(ValueError, match=r"reference.contact='gamma': expected speed or height"):
        config_lib.compose(["reference.contact=gamma"])


def test_the_scene_is_a_config_choice():
    """`scene=flat|steps` (vian_jax/conf/scene/) sets env.scene; left out, the task's env config keeps its own."""
    from vian_jax.learn import runs

    scene = lambda *o: runs.resolved_env(config_lib.compose(list(o))).scene  # noqa: E731
    assert scene() == "steps" and scene("task=backflip") == "flat"
    assert scene("scene=flat") == "flat" and scene("task=backflip", "scene=steps") == "steps"
    assert scene("scene=flat", "env.scene=steps") == "steps"  # the field given on the command line wins
    with pytest.raises(ValueError, match=r"scene=hill: no such scene; expected one of flat, steps"):
        config_lib.compose(["scene=hill"])


def test_train_help_names_every_clip_format():
    from vian_jax import cli

    page = " ".join(cli.train_help().split())
    clip = page[page.index("clip=") : page.index("mapping=")]
    assert all(word in clip for word in ("DeepLabCut CSV/H5", "flat CSV", "SLEAP", "LightningPose", "source_software")), clip
