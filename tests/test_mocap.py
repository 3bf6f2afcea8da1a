"""Real dog mocap -> side-view DeepLabCut track (vian_jax.examples.mocap). Skips without the data."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from vian_jax.examples.mocap import (
    HEAD,
    PELVIS,
    TOE_MARKERS,
    heading,
    load_dog_mocap,
    mocap_truth,
    side_view_track,
)
from vian_jax.motion.keypoints import body_frame, FEET, KeypointsError, load_keypoints


def _shared() -> Path:
    env = os.environ.get("VIAN_SHARED")
    for cand in ([Path(env)] if env else []) + [Path(__file__).resolve().parents[2] / "shared"]:
        if (cand / "data" / "dog_mocap").is_dir():
            return cand
    return Path("/nonexistent")


MOCAP = _shared() / "data" / "dog_mocap"
needs_mocap = pytest.mark.skipif(
    not MOCAP.is_dir(), reason="dog mocap data (VIAN_SHARED/data/dog_mocap) not found; set VIAN_SHARED (docs/data.md)"
)
#: Steady straight segments: walk03 frames 360-510 trot at ~1.8 m/s; walk00 frames 90-480 pace at ~1.1 m/s.
TROT = ("dog_walk03_joint_pos.txt", (360, 510))
PACE = ("dog_walk00_joint_pos.txt", (90, 480))


def _autocorr_period(x: np.ndarray, lo: int, hi: int) -> float:
    x = x - x.mean()
    ac = np.correlate(x, x, "full")[len(x) - 1 :]
    k = lo + int(np.argmax(ac[lo : hi + 1]))
    a, b, c = ac[k - 1], ac[k], ac[k + 1]
    return k + 0.5 * (a - c) / (a - 2 * b + c)


def test_load_dog_mocap_rejects_bad_files(tmp_path):
    bad = tmp_path / "dog_bad_joint_pos.txt"
    bad.write_text("0.1,\t0.2,\t0.3\n")
    with pytest.raises(KeypointsError, match=r"dog_bad_joint_pos\.txt: line 1 has 3 numbers; expected 81"):
        load_dog_mocap(bad)
    with pytest.raises(KeypointsError, match="no such mocap file"):
        load_dog_mocap(tmp_path / "none.txt")


def test_side_view_of_synthetic_markers(tmp_path):
    """A rigid 'dog' sliding along +z at 1 m/s, toes on the floor: exact geometry, no data needed."""
    T = 120
    m = np.zeros((T, 27, 3))
    z = np.arange(T) / 60.0
    m[:, :, 2] = z[:, None]
    m[:, PELVIS] += [0.0, 0.45, 0.0]
    m[:, HEAD] += [0.0, 0.50, 0.55]
    for f, k in TOE_MARKERS.items():
        m[:, k] += [0.1 if f[1] == "L" else -0.1, 0.0, 0.45 if f[0] == "F" else -0.05]
    np.testing.assert_allclose(heading(m), [0, 0, 1], atol=1e-12)
    tr = side_view_track(m, noise_px=0.0, drop_rate=0.0, pixels_per_metre=400.0, camera_distance_m=4.0)
    p = tr.write(tmp_path / "synthetic.csv")
    kp = load_keypoints(p)
    assert kp.fps == 60.0 and kp.image_size == (1280, 720)
    bt = body_frame(kp)
    assert bt.facing == 1
    np.testing.assert_allclose(bt.beta, np.arctan2(0.05, 0.55), atol=1e-3)
    # Midline: 400 px per metre; head-pelvis distance hypot(0.55, 0.05) m.
    assert bt.body_length == pytest.approx(400 * np.hypot(0.55, 0.05), rel=1e-3)
    # Near-side (right) toes are nearer the camera: a little lower in the image and larger scale.
    assert (kp.xy[:, 2, 1] < kp.xy[:, 3, 1]).all()
    assert kp.xy[0, 2, 1] == pytest.approx(kp.image_size[1] - 620 - 400 * 0.35 * (4 / 3.9 - 1), abs=0.01)


@needs_mocap
def test_trot_take_projects_to_sensible_body_frame(tmp_path):
    m = load_dog_mocap(MOCAP / TROT[0])
    assert m.shape == (548, 27, 3)
    truth = mocap_truth(m, frames=TROT[1])
    track = side_view_track(m, frames=TROT[1], source=TROT[0], seed=1)
    path = track.write(tmp_path / "dog_walk03_side.csv")
    kp = load_keypoints(path)
    assert kp.fps == 60.0 and kp.n_frames == 150 and kp.gaps == ()
    assert (kp.likelihood < 0.6).any()  # dropped points were written and then filled
    bt = body_frame(kp)
    assert bt.facing == 1
    assert abs(np.median(bt.beta)) < 0.2 and np.abs(bt.beta).max() < 0.4
    assert (bt.feet[..., 1] < 0).mean() > 0.99  # feet below the body
    assert (bt.feet[:, :2, 0].mean(axis=0) > bt.feet[:, 2:, 0].mean(axis=0).max()).all()  # fore ahead of hind
    head_pelvis = np.linalg.norm((m[360:510, HEAD] - m[360:510, PELVIS])[:, [0, 2]], axis=-1)
    assert bt.body_length == pytest.approx(400 * np.median(head_pelvis), rel=0.15)
    # The 2D track has the 3D stride period.
    P = truth["period_frames"]
    for i in range(4):
        assert _autocorr_period(bt.feet[:, i, 0], int(0.7 * P), int(1.3 * P)) == pytest.approx(P, rel=0.06)
    # Trot: FL half a cycle after FR, the diagonal pairs within about a tenth of a cycle or two.
    off = truth["phase_offsets"]
    assert abs(off["FL"] - 0.5) < 0.1
    assert min(off["RL"], 1 - off["RL"]) < 0.25 and abs(off["RR"] - 0.5) < 0.25
    assert 0.45 < truth["period_s"] < 0.6 and truth["period_autocorr_s"] == pytest.approx(truth["period_s"], rel=0.06)
    assert all(0.25 < d < 0.55 for d in truth["duty_factor"].values())
    assert 1.6 < truth["speed_m_s"] < 2.0


@needs_mocap
def test_pace_take_truth():
    m = load_dog_mocap(MOCAP / PACE[0])
    truth = mocap_truth(m, frames=PACE[1])
    off = truth["phase_offsets"]
    # Pace: same-side feet together, left and right half a cycle apart.
    assert min(off["RR"], 1 - off["RR"]) < 0.06 and abs(off["FL"] - 0.5) < 0.06 and abs(off["RL"] - 0.5) < 0.06
    assert truth["period_s"] == pytest.approx(truth["period_autocorr_s"], rel=0.05)
    assert truth["n_cycles"] > 8
    assert set(truth["footfall_order"]) == set(FEET)


@needs_mocap
def test_side_view_errors():
    m = load_dog_mocap(MOCAP / TROT[0])
    with pytest.raises(KeypointsError, match="out of range"):
        side_view_track(m, frames=(500, 600))
    with pytest.raises(KeypointsError, match="pelvis moves only"):
        side_view_track(m, frames=(0, 100))  # the dog stands still at the start of the take
