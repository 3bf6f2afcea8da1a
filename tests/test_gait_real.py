"""Gait analysis on real and damaged tracks (docs/gait_accuracy.md): period, contact, phases, warnings.

- a real dog walk from motion capture, filmed from the side with pose-estimator noise, whose peak
  spacing varies from stride to stride (skips without the dog mocap, docs/data.md);
- a generated 445-frame horse walk with 35-40 % of the foot samples missing in runs and a camera that
  follows the horse (the ground line moves in the image);
- the last 100 frames of the built-in horse walk.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from vian_jax.examples import example_truth, load_example
from vian_jax.motion import reference as R
from vian_jax.motion.keypoints import body_frame, load_keypoints

SHARED = Path(os.environ.get("VIAN_SHARED", Path(__file__).resolve().parents[2] / "shared"))
MOCAP = SHARED / "data" / "dog_mocap"
needs_mocap = pytest.mark.skipif(not MOCAP.is_dir(), reason=f"dog mocap data not found at {MOCAP} (set VIAN_SHARED; docs/data.md)")


def _circ(a, b) -> np.ndarray:
    d = np.mod(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), 1.0)
    return np.minimum(d, 1.0 - d)


@needs_mocap
def test_real_dog_walk_with_stride_variation_is_measured_not_refused(tmp_path):
    """walk05 frames 150-390: 4 s, 5.6 strides at 0.7-1 m/s, touch-down interval CV 0.07 in 3D; with
    4 px of pose noise the peak intervals scatter (CV 0.18, mean 6 % short) and the old rule refused
    ("peak spacing is irregular ... CV 0.19 > 0.15")."""
    from vian_jax.examples.mocap import load_dog_mocap, mocap_truth, side_view_track

    m = load_dog_mocap(MOCAP / "dog_walk05_joint_pos.txt")
    frames = (150, 390)
    truth = mocap_truth(m, frames=frames)
    track = side_view_track(m, frames=frames, seed=1, noise_px=4.0, drop_rate=0.02, cross_px=(200.0, 1100.0))
    kp = load_keypoints(track.write(tmp_path / "walk05_side.csv"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", R.GaitWarning)
        ref, details = R.build_reference(kp, return_details=True)
    est = details.period
    assert est.interval_cv > 0.15  # what the old limit refused
    assert est.frames == pytest.approx(truth["period_frames"], rel=0.02)
    assert est.confidence > 0.3 and est.supported_by
    g = R.gait_summary(ref)
    true_off = np.array([truth["phase_offsets"][f] for f in R.FOOT_NAMES])
    assert _circ(g.offsets, true_off).max() < 0.1, (g.offsets, true_off)
    true_duty = np.array([truth["duty_factor"][f] for f in R.FOOT_NAMES])
    assert np.abs(g.duty - true_duty).max() < 0.12, (g.duty, true_duty)  # the height rule: 0.13-0.48


def _following_camera_horse(tmp_path: Path, missing: float = 0.38, seed: int = 5) -> tuple[Path, dict]:
    """A 445-frame generated horse walk; the camera follows the horse (pans with it and tilts with
    its trunk's bob and a slow drift, so the ground line moves in the image); every foot loses
    ``missing`` of its samples in runs of 8-20 frames (low likelihood)."""
    from vian_jax.examples import generate as G
    from vian_jax.motion.keypoints.dlc import write_dlc_csv

    p = dataclasses.replace(G.GAITS["horse_walk"], duration_s=445 / 30)
    world, contact, _ = G.gait_kinematics(p)
    clean = G.project(world, p.camera, p.facing, p.fps)
    xy, lik, _ = G.corrupt(clean, world, dataclasses.replace(p.corruption, seed=seed))
    t = np.arange(len(xy)) / p.fps
    rump_bob = world[:, 1, 2] - world[:, 1, 2].mean()
    v_shift = p.camera.ppm * rump_bob * 0.8 + 40.0 * np.sin(2 * np.pi * t / 9.0)  # y down: the image moves
    xy[..., 1] += v_shift[:, None]
    rng = np.random.default_rng(seed)
    lost = np.zeros((len(xy), 4), dtype=bool)
    for i in range(4):
        while lost[:, i].mean() < missing:
            a = int(rng.integers(0, len(xy) - 8))
            lost[a : a + int(rng.integers(8, 21)), i] = True
    lik[:, 2:][lost] = 0.05
    path = write_dlc_csv(tmp_path / "horse_follow.csv", xy, lik, G.BODYPARTS, fps=p.fps, image_size=p.camera.image_size)
    truth = {"period_frames": p.period_s * p.fps, "duty": np.array(p.duty_factor), "offsets": np.array(p.phase_offsets)}
    return path, truth


def test_horse_with_missing_hooves_and_a_following_camera(tmp_path):
    """Old code: the longest complete span was a few frames long and the clip was refused; with the
    period forced, heights against the image row gave duty factors far below the walk's ~0.6."""
    path, truth = _following_camera_horse(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kp = load_keypoints(path, "vian")
        ref, details = R.build_reference(kp, return_details=True)
    from vian_jax.motion.period import finite_runs

    complete = np.isfinite(body_frame(kp).feet).all(axis=(1, 2))
    assert max(b - a for a, b in finite_runs(complete)) < 2 * truth["period_frames"]  # no 2 whole cycles
    assert details.period.frames == pytest.approx(truth["period_frames"], rel=0.02)
    g = R.gait_summary(ref)
    # The speed rule's bias on the generator (the swing starts and ends slowly): about +0.05.
    assert np.all(g.duty - truth["duty"] > -0.03) and np.all(g.duty - truth["duty"] < 0.1), g.duty
    assert _circ(g.offsets, truth["offsets"]).max() < 0.05, g.offsets
    assert g.order == ("FR", "RL", "FL", "RR")


def test_heights_against_the_ground_line_of_the_stance_feet():
    # Two feet alternating stance (height 0) and swing (a bump of 20 px), the far one 8 px higher in
    # the image, and the whole image moving up and down by 30 px: the ground line takes the motion.
    T, p = 300, 30.0
    t = np.arange(T, dtype=np.float64)
    ph = np.mod(t / p, 1.0)
    swing = lambda q: np.where(q < 0.4, 20.0 * np.sin(np.pi * q / 0.4) ** 2, 0.0)  # noqa: E731
    cam = 30.0 * np.sin(2 * np.pi * t / 97.0) + 10.0 * np.sin(4 * np.pi * t / p)
    z = np.stack([swing(ph), swing(np.mod(ph + 0.5, 1.0)) + 8.0], axis=1) + cam[:, None]
    g, off = R.ground_line(z, p)
    h = z - g[:, None] - off
    assert off[1] - off[0] == pytest.approx(8.0, abs=0.5)
    stance = np.stack([swing(ph), swing(np.mod(ph + 0.5, 1.0))], axis=1) == 0.0
    # Against 30 + 10 px of camera motion: the fast part is smoothed a little.
    assert np.percentile(np.abs(h[stance]), 95) < 2.0 and np.abs(h[stance]).max() < 6.0
    np.testing.assert_allclose(h[~stance].max(), 20.0, atol=3.0)


def _last_frames(name: str, n: int):
    tr = body_frame(load_example(name))
    T = tr.beta.shape[0]
    sl = slice(T - n, T)
    return dataclasses.replace(tr, beta=tr.beta[sl], feet=tr.feet[sl], t=tr.t[sl] - tr.t[T - n], origin=tr.origin[sl])


def test_last_100_frames_of_the_horse_walk_give_the_right_phases():
    """Old code: RL touch-down phase 0.50 (truth 0.25), footfall order FR -> FL+RL -> RR, no warning
    (tracking noise on RL's stance crossed the gamma line; the longest stance run started mid-stance)."""
    truth = example_truth("horse_walk")
    with warnings.catch_warnings():
        warnings.simplefilter("error", R.GaitWarning)  # and no contradiction left to warn about
        ref = R.build_reference(_last_frames("horse_walk", 100))
    g = R.gait_summary(ref)
    true_off = np.array([truth["phase_offsets"][f] for f in R.FOOT_NAMES])
    assert _circ(g.offsets, true_off).max() < 0.03, g.offsets
    assert g.order == ("FR", "RL", "FL", "RR")
    assert g.warnings == ()


def test_single_swing_contact_hand_values():
    # The gamma rule on a 10-sample cycle with a ripple above the line in the stance (sample 7).
    z = np.array([[0.0, 0.0, 5.0, 10.0, 6.0, 0.0, 0.2, 1.5, 0.1, 0.0]]).T
    d, line = R.contact_from_height(z, 0.1)  # line 1.0
    assert d[:, 0].tolist() == [1, 1, 0, 0, 0, 1, 1, 0, 1, 1]
    assert R.stance_runs(d).tolist() == [2]
    c = R.single_swing_contact(d, z)
    assert c[:, 0].tolist() == [1, 1, 0, 0, 0, 1, 1, 1, 1, 1]
    assert R.stance_runs(c).tolist() == [1]
    # A foot always on the ground is left alone.
    np.testing.assert_array_equal(R.single_swing_contact(np.ones((10, 1)), np.zeros((10, 1))), np.ones((10, 1)))


def test_contradicting_gait_figures_are_warned_about(capsys):
    # A trot whose RL contact is shifted by a quarter cycle while its forward swing is not: the
    # touch-down by height disagrees with the end of the forward swing, and the hind feet are no
    # longer half a cycle apart. gait_summary lists it, describe prints it, build_reference warns.
    ref = R.sine_reference(n=100)
    contact = np.asarray(ref.contact).copy()
    foot = np.asarray(ref.foot).copy()
    contact[:, 3] = np.roll(contact[:, 3], 25)
    foot[:, 3, 1] = np.roll(foot[:, 3, 1], 25)
    bad = dataclasses.replace(ref, contact=contact, foot=foot)
    g = R.gait_summary(bad)
    assert any("RL touches down at phase 0.25" in w and "ends its forward swing at 0.01" in w for w in g.warnings), g.warnings
    assert any("hind feet touch down 0.75 cycle apart" in w for w in g.warnings), g.warnings
    assert "warning: RL touches down" in R.describe(bad)
    assert R.gait_summary(ref).warnings == ()
    from vian_jax.motion import plots

    fig = plots.gait_figure(bad)  # the gait diagram draws the warnings under the bars
    assert any("warning: RL touches down" in t.get_text() for a in fig.axes for t in a.texts)


def _score(first_peak: int, T: int = 55) -> np.ndarray:
    """A foot's ground-speed score: swing peaks (2) every 20 frames from ``first_peak``; after each
    peak 1, 0.5, ten frames of stance at 0.1 with a noise spike to 0.5 on the 5th, then 0.4, 1 and
    a ramp to the next peak; NaN before the first peak."""
    stride = np.r_[2.0, 1.0, 0.5, [0.1] * 4, 0.5, [0.1] * 5, 0.4, 1.0, 1.5, 1.8, 1.9, 1.95, 1.98]
    s = np.full(T, np.nan)
    for k in range(first_peak, T, 20):
        s[k : k + 20] = stride[: T - k]
    return s


def test_stance_times_hand_values():
    # FR: peaks at 5, 25, 45. Stride 5..25: first below 0.3 at frame 8 (7: 0.5, 8: 0.1 -> 7.5),
    # last at 17 (17: 0.1, 18: 0.4 -> 17 + 2/3); the spike at 12 crosses 0.3 but splits nothing.
    # FL: the same 5 frames later. The stride after the last peak is not whole: left out.
    score = np.stack([_score(5), _score(10)], axis=1)
    st = R.stance_times(score, 20.0, 0.3)
    np.testing.assert_allclose(st.touchdown[0], [7.5, 27.5])
    np.testing.assert_allclose(st.liftoff[0], [17 + 2 / 3, 37 + 2 / 3])
    np.testing.assert_allclose(st.touchdown[1], [12.5, 32.5])
    duty, phase, strides = R.stance_figures_frames(st, 20.0)
    np.testing.assert_allclose(duty, [(17 + 2 / 3 - 7.5) / 20] * 2)
    np.testing.assert_allclose(phase, [0.0, 0.25])
    assert strides.tolist() == [1, 1]
    # The one-cycle contact from them: 8 samples, FR down for 0.5 from 0, FL for 0.25 from 0.9.
    c = R.contact_from_stance(np.array([0.5, 0.25]), np.array([0.0, 0.9]), 8)
    assert c[:, 0].tolist() == [1, 1, 1, 1, 0, 0, 0, 0]
    assert c[:, 1].tolist() == [1, 1, 0, 0, 0, 0, 0, 0]


def _damaged_mocap(take: str, setting: str, tmp_path: Path):
    from vian_jax.examples.damage import damage, load_scene, preset

    scene = load_scene(MOCAP / f"dog_{take}_joint_pos.txt")
    camera, dmg = preset(setting, scene, seed=0)
    clip = damage(scene, camera, dmg)
    return load_keypoints(clip.write(tmp_path / f"{take}_{setting}.csv")), clip.truth


@needs_mocap
@pytest.mark.parametrize("take, setting", [("walk05", "sparse"), ("walk02", "noise"), ("walk05", "noise")])
def test_damaged_mocap_duty_and_phase_within_the_targets(tmp_path, take, setting):
    """Contact decided frame by frame before the fold. Old code (the speed rule on the folded cycle):
    walk05 sparse duty -0.08 (RR), walk02 noise +0.05 / phase +0.03, walk05 noise -0.08 (RL)."""
    kp, truth = _damaged_mocap(take, setting, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = R.build_reference(kp)
    g = R.gait_summary(ref)
    true_duty = np.array([truth["duty_factor"][f] for f in R.FOOT_NAMES])
    true_off = np.array([truth["phase_offsets"][f] for f in R.FOOT_NAMES])
    assert np.abs(g.duty - true_duty).max() <= 0.05, (g.duty, true_duty)
    assert _circ(g.offsets, true_off).max() <= 0.03, (g.offsets, true_off)
    assert R.contact_from_stance(g.duty, g.touchdown, ref.n).tolist() == np.asarray(ref.contact).tolist()


@needs_mocap
def test_a_canter_is_described_not_warned_about(tmp_path):
    """The real canter of experiments/mocap_clips.py (run02, following camera, moderate damage): its
    girdles are both asymmetric and its feet retract before touch-down, as a canter's do. Old code:
    three GaitWarnings (fore 0.85 and hind 0.18 cycle apart "not half a cycle as in a walk, trot or
    pace", FL touching down 0.11 after the end of its forward swing)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("mocap_clips", Path(__file__).resolve().parents[1] / "experiments" / "mocap_clips.py")
    mc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mc)
    from vian_jax.examples.damage import damage, load_scene

    scene = load_scene(MOCAP / mc.CLIPS["dog_canter"][0])
    clip = damage(scene, dataclasses.replace(scene.camera, **mc.CAMERA), dataclasses.replace(mc.DAMAGE, seed=2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        kp = load_keypoints(clip.write(tmp_path / "dog_canter.csv"))
        warnings.simplefilter("error", R.GaitWarning)
        ref = R.build_reference(kp)
    g = R.gait_summary(ref)
    assert g.warnings == ()
    assert g.order == tuple(clip.truth["footfall_beats"]) == ("FR", "RR", "RL", "FL")
    # The same figures with one girdle put back to half a cycle are a contradiction again.
    assert any("fore feet touch down" in w for w in R.gait_checks(ref, dataclasses.replace(
        g, touchdown=np.array([0.0, 0.85, 0.5, 0.0]), offsets=np.array([0.0, 0.85, 0.5, 0.0]))))
