"""The whole motion-adaptor pipeline on real dog motion capture, filmed from the side.

A steady segment of a mocap take is projected to a DeepLabCut-style CSV by
`vian_jax.examples.mocap.side_view_track` (pixel noise, dropped points), read back with
`load_keypoints`, and turned into a reference by `build_reference` (period, X-11, scaling, fold,
contact). The result is compared with what the 3D data says (`mocap_truth`: stance from the toes'
forward speed) and with the paper's contact rule applied directly to the 3D toe heights.

Skips when the dog mocap (VIAN_SHARED/data/dog_mocap, docs/data.md) is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from vian_jax.motion import reference as R


def _shared() -> Path:
    env = os.environ.get("VIAN_SHARED")
    for cand in ([Path(env)] if env else []) + [Path(__file__).resolve().parents[2] / "shared"]:
        if (cand / "data" / "dog_mocap").is_dir():
            return cand
    return Path(__file__).resolve().parents[2] / "shared"


MOCAP = _shared() / "data" / "dog_mocap"
pytestmark = pytest.mark.skipif(
    not MOCAP.is_dir(), reason=f"dog mocap data not found at {MOCAP} (set VIAN_SHARED to the shared folder)"
)

#: Steady, straight segments (frames at 60 fps), checked for steady inter-limb phases:
#: a trot at ~1.9 m/s (diagonal pairs) and a pace at ~1.1 m/s (lateral pairs).
TAKES = {
    "trot": ("dog_walk04_joint_pos.txt", (240, 548), ("FR+RL", "FL+RR")),
    "pace": ("dog_walk00_joint_pos.txt", (180, 480), ("FR+RR", "FL+RL")),
}


def _circ(a, b):
    d = np.mod(np.asarray(a) - np.asarray(b), 1.0)
    return np.minimum(d, 1.0 - d)


@pytest.fixture(scope="module", params=sorted(TAKES))
def take(request, tmp_path_factory):
    from vian_jax.examples.mocap import load_dog_mocap, mocap_truth, side_view_track
    from vian_jax.motion.keypoints import load_keypoints

    fname, frames, beats = TAKES[request.param]
    markers = load_dog_mocap(MOCAP / fname)
    truth = mocap_truth(markers, frames=frames)
    csv = side_view_track(markers, frames=frames, source=fname, seed=1).write(
        tmp_path_factory.mktemp(request.param) / f"{Path(fname).stem}_side.csv"
    )
    kp = load_keypoints(csv)  # mapping and fps from the CSV and its sidecar, as for any DLC file
    ref, details = R.build_reference(kp, return_details=True)
    ref_h, details_h = R.build_reference(kp, contact="height", return_details=True)
    return {"ref_height": ref_h, "details_height": details_h, "name": request.param, "markers": markers[frames[0] : frames[1]], "truth": truth, "beats": beats,
            "ref": ref, "details": details, "csv": csv}


def test_period_matches_the_3d_data(take):
    truth = take["truth"]
    ref, details = take["ref"], take["details"]
    assert details.period.frames == pytest.approx(truth["period_frames"], rel=0.03)
    assert float(ref.period) == pytest.approx(truth["period_s"], rel=0.03)
    assert float(ref.period) == pytest.approx(truth["period_autocorr_s"], rel=0.03)
    assert dict(ref.meta)["source"] == str(take["csv"])


def test_footfall_pattern_matches_the_3d_data(take):
    truth = take["truth"]
    g = R.gait_summary(take["ref"])
    true_off = np.array([truth["phase_offsets"][f] for f in R.FOOT_NAMES])
    # Which feet strike together, and in which order the beats come, agree with the 3D data.
    assert R.footfall_order(true_off, together=0.15) == take["beats"]
    assert R.footfall_order(g.offsets, together=0.15) == take["beats"], g.offsets
    # Touch-down phases and duty factors by the speed rule (the default), which measures what the 3D
    # truth does: stance while the toe moves over the ground at under 0.3 of the body's speed. (The
    # height rule puts the hind touch-downs up to ~0.12 cycle earlier; see the next test.)
    assert _circ(g.offsets, true_off).max() < 0.05, (g.offsets, true_off)
    true_duty = np.array([truth["duty_factor"][f] for f in R.FOOT_NAMES])
    np.testing.assert_allclose(g.duty, true_duty, atol=0.11)


def test_pipeline_reproduces_the_contact_rule_on_the_3d_toe_heights(take):
    from vian_jax.examples.mocap import TOE_MARKERS

    ref, details = take["ref_height"], take["details_height"]  # the paper's gamma rule
    heights = np.stack([take["markers"][:, TOE_MARKERS[f], 1] for f in R.FOOT_NAMES], axis=1)  # Y up [m]
    folded, _, _ = R.fold_cycles(heights, details.period.frames, R.DEFAULT_GRID)
    folded -= folded.min(axis=0)
    d, line = R.contact_from_height(folded, R.DEFAULT_GAMMA)
    onsets = R.stance_onsets(d, folded, line)
    rule_off = np.mod(onsets - onsets[0], 1.0)
    g = R.gait_summary(ref)
    # From a noisy 2D projection, through X-11 and the fold, the same touch-downs and duty factors
    # as the rule gives on the clean 3D heights. (Duty factors move more: a flat stance lies close to
    # the threshold line, and the camera's perspective tilts a toe's image height as it moves in depth.)
    assert _circ(g.offsets, rule_off).max() < 0.04, (g.offsets, rule_off)
    np.testing.assert_allclose(g.duty, d.mean(axis=0), atol=0.11)
