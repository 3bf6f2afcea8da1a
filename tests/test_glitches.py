"""A tracker's glitches on the built-in horse walk written as a flat table: lasting label swaps, frozen
points, jumps, roles mapped to the wrong body part, a standing animal; and the swap repair on clean
real files, where it must change nothing (skipped without the shared folder)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from vian_jax import examples
from vian_jax.motion.keypoints import KeypointsError, KeypointsWarning, ROLES, load_keypoints, read_dlc

from test_keypoints import VIAN_PARTS
from test_keypoints_real import MOCAP, MOUSE15, MOUSE17, MOUSE_FPS, _write_flat, needs_mocap, needs_mouse


def horse() -> tuple[np.ndarray, np.ndarray]:
    """The built-in horse walk's (T, 6, 2) image coordinates (y down) and (T, 6) likelihoods, ROLES order."""
    table = read_dlc(examples.example_path("horse_walk"))
    series = [table.series(None, p) for p in VIAN_PARTS]
    return np.stack([s[0] for s in series], 1), np.stack([s[1] for s in series], 1)


def horse_table(tmp_path: Path, xy: np.ndarray, lik: np.ndarray, name: str = "walk.csv") -> Path:
    """`xy`, `lik` as a flat table (frame, <part>_x, <part>_y, <part>_likelihood) with the horse's sidecar."""
    path = _write_flat(tmp_path / name, xy, lik, VIAN_PARTS, "_")
    side = json.loads(examples.example_path("horse_walk").with_suffix(".json").read_text())
    path.with_suffix(".json").write_text(json.dumps({"fps": side["fps"], "image_size": side["image_size"]}))
    return path


def quiet_load(path: Path, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", KeypointsWarning)
        return load_keypoints(path, *args, **kw)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The undamaged horse walk as a flat table, loaded."""
    xy, lik = horse()
    return quiet_load(horse_table(tmp_path_factory.mktemp("clean"), xy, lik))


# ---------------------------------------------------------------------------------------------- #
# Lasting left/right swaps


@pytest.mark.parametrize("start", [60, 100, 120, 140])
def test_a_fore_foot_swap_to_the_end_is_undone_wherever_it_starts(tmp_path, clean, start):
    """Before, the swap from frame 120 was missed: the flicker repair took its first frame (119, whose
    right neighbour was already swapped) for a one-frame flicker, and the lasting swap then started
    at 119, where the constant-velocity prediction needed frame 117, in which FL is occluded."""
    xy, lik = horse()
    xy[start:, [2, 3]], lik[start:, [2, 3]] = xy[start:, [3, 2]], lik[start:, [3, 2]]
    path = horse_table(tmp_path, xy, lik)
    back = f"[{start}:180]" if start >= 90 else f"[0:{start}]"  # the labelling most frames share is kept
    with pytest.warns(KeypointsWarning, match=rf"FR/FL labels exchanged at frame\(s\) {start} .*swapped back in frames \{back[:-1]}\]"):
        kp = load_keypoints(path)
    assert f"FR/FL labels exchanged at frame(s) {start} " in kp.summary()
    feet = kp.xy[:, 2:4] if start >= 90 else kp.xy[:, [3, 2]]
    np.testing.assert_allclose(feet, clean.xy[:, 2:4], atol=1e-6)


# ---------------------------------------------------------------------------------------------- #
# Frozen points and jumps


def _gait(kp):
    from vian_jax.motion import reference as R

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return R.gait_summary(R.build_reference(kp))


def _circ(a, b) -> float:
    d = np.mod(np.asarray(a, float) - np.asarray(b, float), 1.0)
    return float(np.minimum(d, 1.0 - d).max())


def test_a_foot_frozen_for_the_whole_clip_is_refused_naming_it(tmp_path):
    """Before: exit 0 and a reference whose FR was a fixed pixel swept through the body frame."""
    xy, lik = horse()
    xy[:, 2], lik[:, 2] = xy[50, 2], 0.99
    with pytest.raises(KeypointsError, match=r"walk\.csv: FR \(front_right_foot\) missing in 100% of frames \(tracker glitches read "
                       r"as missing: FR \(front_right_foot\) frozen frames 0\.\.179 \(still at \(\d+, \d+\) px while the ground under the other feet moved"):
        quiet_load(horse_table(tmp_path, xy, lik))


def test_a_foot_frozen_for_a_stretch_becomes_a_gap_and_is_named(tmp_path, clean):
    xy, lik = horse()
    xy[40:100, 2], lik[40:100, 2] = xy[40, 2], 0.99
    with pytest.warns(KeypointsWarning, match=r"tracker glitch\(es\) read as missing .*FR \(front_right_foot\) frozen frames 40\.\.99"):
        kp = load_keypoints(horse_table(tmp_path, xy, lik))
    assert not np.isfinite(kp.xy[41:99, 2]).any() and "FR (front_right_foot) frozen frames 40..99" in kp.summary()
    assert np.array_equal(kp.xy[:, 3:], clean.xy[:, 3:], equal_nan=True)


def test_a_foot_that_jumps_400_px_for_12_frames_becomes_a_gap(tmp_path, clean):
    """Before: read as the foot's motion, FR's duty factor and phases off, no word of it."""
    xy, lik = horse()
    xy[60:72, 2, 0] += 400.0
    lik[60:72, 2] = 0.99
    with pytest.warns(KeypointsWarning, match=r"FR \(front_right_foot\) jump frames 60\.\.71 \(4\d\d px in one frame, 3\d body lengths per second; at most 25\)"):
        kp = load_keypoints(horse_table(tmp_path, xy, lik))
    assert not np.isfinite(kp.xy[60:72, 2]).any()
    got, want = _gait(kp), _gait(clean)
    assert np.abs(got.duty - want.duty).max() < 0.05 and _circ(got.offsets, want.offsets) < 0.05


def test_spikes_every_15th_frame_are_gaps_filled_and_named_in_one_line(tmp_path, clean):
    """Before: FL read 0.98 of a cycle after FR instead of 0.5, RR 0.45 instead of 0.75."""
    xy, lik = horse()
    xy[::15, 2, 0] += 500.0
    lik[::15, 2] = 0.99
    with pytest.warns(KeypointsWarning) as caught:
        kp = load_keypoints(horse_table(tmp_path, xy, lik))
    line = next(str(w.message) for w in caught if "tracker glitch" in str(w.message))
    assert "12 tracker glitch(es) read as missing" in line
    assert "FR (front_right_foot) jump at frames 0, 15, 30, 45, 60, 75, 90, 105, 120, 135, 150, 165" in line, line
    assert {g.start for g in kp.glitches} == set(range(0, 180, 15))
    got, want = _gait(kp), _gait(clean)
    assert np.abs(got.duty - want.duty).max() < 0.05 and _circ(got.offsets, want.offsets) < 0.05


def test_a_jump_that_never_comes_back_is_refused_in_one_line(tmp_path):
    xy, lik = horse()
    xy[90:, 2, 0] += 400.0
    lik[90:, 2] = 0.99
    with pytest.raises(KeypointsError, match=r"walk\.csv: FR \(front_right_foot\) jumps 4\d\d px at frame 90 \(3\d body lengths per second at "
                       r"30 fps; an animal moves at most 25\) and does not jump back.*frames=START:STOP") as err:
        quiet_load(horse_table(tmp_path, xy, lik))
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------------------------------------- #
# An animal that does not walk


@pytest.mark.parametrize("motion", [0.0, 0.1])
def test_a_standing_or_swaying_animal_is_refused_with_no_period_to_pass(tmp_path, capfd, motion):
    """The horse standing still (its first frame, 1.2 px of tracking noise), or swaying in place at a
    tenth of its walk's motion. Before: "pass period=0.315", and with that period a gait of noise."""
    from vian_jax.motion import reference as R
    from vian_jax.motion.reference_cli import main as reference_main

    xy, lik = horse()
    rng = np.random.default_rng(0)
    still = xy[0] + motion * (xy - xy[0]) + rng.normal(0.0, 1.2, xy.shape)
    kp = quiet_load(horse_table(tmp_path, still, lik))
    expected = (r"walk\.csv: the animal does not walk in the clip: its body moves over the ground at 0\.0\d\d body lengths "
                r"per second .*no gait period can be measured or given")
    for period in (None, 0.315):
        with pytest.raises(R.ReferenceBuildError, match=expected) as err:
            R.build_reference(kp, period=period)
        assert "pass period" not in str(err.value) and "\n" not in str(err.value)
    assert reference_main([str(kp.source), "--period", "0.315"]) != 0
    lines = capfd.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "does not walk in the clip" in lines[0], lines


# ---------------------------------------------------------------------------------------------- #
# A role mapped to the wrong body part


def test_head_and_a_foot_exchanged_in_the_mapping_is_an_error_naming_both(tmp_path):
    """Before: exit 0, duty factors 0.44 0.25 0.50 0.22 and only general gait warnings."""
    xy, lik = horse()
    path = horse_table(tmp_path, xy, lik)
    wrong = dict(zip(ROLES, VIAN_PARTS)) | {"head": "front_right_foot", "FR": "head"}
    with pytest.raises(KeypointsError, match=r"walk\.csv: FR \(head\) never stands still on the ground \(in 0% of the frames, the feet "
                       r"in \d+%\): it moves like a body point.*head \(front_right_foot\) stands still on the ground in \d+% of the "
                       r"frames, as a foot does.*swap them: mapping\.head=head mapping\.FR=front_right_foot") as err:
        quiet_load(path, wrong)
    assert "\n" not in str(err.value)
    quiet_load(path, dict(zip(ROLES, VIAN_PARTS)))  # the right mapping passes


# ---------------------------------------------------------------------------------------------- #
# The swap repair on clean real files changes nothing


def _unrepaired(path, mapping=None, **kw):
    """The file loaded with and without the swap repair."""
    return quiet_load(path, mapping, **kw), quiet_load(path, mapping, fix_swaps=False, **kw)


@needs_mocap
@pytest.mark.parametrize("take", [f"dog_walk0{i}_joint_pos.txt" for i in range(5)])
def test_the_swap_repair_changes_nothing_on_the_dog_walks_filmed_without_swaps(tmp_path, take):
    """The dog mocap walks (the steadiest stretch of each take) through the virtual side camera, with
    1 px noise and a panning camera, and no swap injected: no swap is found and no point moves."""
    from vian_jax.examples.damage import damage, load_scene, preset

    scene = load_scene(MOCAP / take)
    path = damage(scene, *preset("panning", scene)).write(tmp_path / "dog.csv")
    kp, plain = _unrepaired(path, "vian")
    assert kp.swaps == () and kp.glitches == ()
    assert np.array_equal(kp.xy, plain.xy, equal_nan=True)


@needs_mouse
@pytest.mark.parametrize("path", [MOUSE15, MOUSE17], ids=["Mouse15", "Mouse17"])
def test_the_swap_repair_finds_no_swap_between_real_mouse_points(path):
    """The real mouse clips have no left/right pairs (the near side only), so the repair is run on the
    pairs of tracked points that lie nearest each other and never trade labels: each paw with the
    joint above it (front paw and wrist, hind paw and ankle). Nothing is exchanged and no glitch found."""
    from vian_jax.motion.keypoints import core

    parts = {"head": "Nose", "rump": "Tail base", "FR": "Front paw tao", "FL": "Wrist", "RR": "Hind paw tao", "RL": "Ankle"}
    table = core.read_table(path)
    xy, lik, _ = core._read_roles(table, None, parts, str(path))
    from vian_jax.motion.keypoints import apply_likelihood_cutoff

    xy = apply_likelihood_cutoff(xy, lik, 0.6)
    repaired, swaps, notes = core._undo_swaps(xy, np.ones(6, bool), True)
    assert swaps == () and notes == ()
    assert np.array_equal(repaired, xy, equal_nan=True)
    for side in ("R", "L"):
        kp, plain = _unrepaired(path, {"head": "Nose", "rump": "Tail base", f"F{side}": "Front paw tao", f"R{side}": "Hind paw tao"}, fps=MOUSE_FPS)
        assert kp.swaps == () and kp.glitches == () and np.array_equal(kp.xy, plain.xy, equal_nan=True)
