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
from test_keypoints_real import _write_flat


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
