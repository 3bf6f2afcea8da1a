"""experiments/clip_suite.py: the synthetic clips read as their truth, and the table of real run folders."""

import json
import shutil

import numpy as np
import pytest
from experiments_util import load_experiment
from smoke_run import smoke_run_dir

from vian_jax.motion.keypoints import load_keypoints
from vian_jax.motion.reference import build_reference, gait_summary

suite = load_experiment("clip_suite")
SYNTHETIC = [name for name, _ in suite._synthetic_params().items()]
#: Known misreadings, measured at the commit that added the suite, against the generator's truth (the
#: foot exactly still on the ground): the speed rule reads the duty factors of the fast trot 0.50-0.55
#: (truth 0.43-0.45), the pace 0.57 (0.50) and the slowest walk 0.68-0.70 (0.72-0.75). Two causes: the
#: rule calls a foot in stance below 0.3 of the body speed, so the swing's slow ends count (about +0.1
#: at duty 0.45: a difference of definition, as the mocap truth uses the rule's); and its velocity fit
#: over 0.15 of a cycle widens the swings of slow cycles (about -0.08 on the 1.6 s walk at 30 fps).
#: Each case is checked to be still there: a fix makes it fail, then remove it here.
DUTY_MISREAD = {"fast_trot", "pace", "slowest_walk_ls"}


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    return out, {c.name: c for c in suite.make(out, shared=out / "no_shared")}


def _circular(a: float, b: float) -> float:
    d = (a - b) % 1.0
    return min(d, 1.0 - d)


@pytest.mark.parametrize("name", SYNTHETIC)
def test_each_synthetic_clip_reads_as_its_truth(clips, name):
    """Period within 2 %, touch-down phases within 0.1 cycle, duty factors within 0.05 (or, for the
    clips of DUTY_MISREAD, still misread)."""
    out, by_name = clips
    truth = by_name[name].truth
    ref = build_reference(load_keypoints(out / "clips" / f"{name}.csv", None), use_x11=True)
    s = gait_summary(ref)
    assert abs(float(ref.period) - truth["period_s"]) <= 0.02 * truth["period_s"], (name, float(ref.period))
    offsets = [truth["phase_offsets"][f] for f in ("FR", "FL", "RR", "RL")]
    assert max(_circular(a, b) for a, b in zip(s.offsets, offsets)) <= 0.1, (name, s.offsets, offsets)
    duty_error = np.abs(np.asarray(s.duty) - np.array([truth["duty_factor"][f] for f in ("FR", "FL", "RR", "RL")])).max()
    if name in DUTY_MISREAD:
        assert duty_error > 0.05, f"{name}: its duty factors now read within 0.05: remove it from DUTY_MISREAD"
    else:
        assert duty_error <= 0.05, (name, s.duty, truth["duty_factor"])


def test_the_suite_without_shared_data_is_the_built_in_and_synthetic_clips(clips):
    _, by_name = clips
    assert {c.source for c in by_name.values()} == {"built-in", "synthetic"}
    assert len(by_name) == 2 + len(SYNTHETIC)


@pytest.mark.slow
def test_the_table_reads_each_seed_of_real_run_folders(tmp_path_factory, tmp_path):
    run = smoke_run_dir(tmp_path_factory)
    clip = suite.SuiteClip("horse_walk", "built-in", "lateral-sequence walk", ("gait=horse",), {"period_s": 1.05})
    for seed in (0, 1):
        shutil.copytree(run, tmp_path / "runs" / f"horse_walk_seed-{seed}")
    md = suite.write_table(tmp_path, [clip]).read_text()
    row = next(line for line in md.splitlines() if line.startswith("| horse_walk"))
    cells = [c.strip() for c in row.split("|")]
    assert cells[4].startswith("1.050 / 1.05"), cells  # the truth and what the reference read
    failures = json.loads((run / "eval.json").read_text())["failures"]  # a smoke run's 4 short trials
    short = ",".join(f"{w} {failures[k]}" for k, w in (("fell", "fell"), ("left_corridor", "left"), ("out_of_time", "time"))
                     if failures[k])
    assert sum(failures.values()) == 4
    assert cells[7] == f"0: 0.00 ({short}) / -; 1: 0.00 ({short}) / -", cells  # no C engine in these folders
    assert cells[8] == "no" and "0 of 1 clips" in md
