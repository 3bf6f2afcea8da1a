"""Key frames of aperiodic clips (paper eq. for theta_mean; vian_jax.motion.keyframes)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vian_jax.motion import keyframes as kf


def test_keyframe_mask_is_the_papers_inequality_on_hand_made_sequences():
    # theta: 0, 1, 2, 2.5, 2.5, 2.5, 3.5, 3.6  (rate before / after at each interior frame)
    th = jnp.array([0.0, 1.0, 2.0, 2.5, 2.5, 2.5, 3.5, 3.6])
    # t=1: 1 > 1 + d? no. t=2: 1 > 0.5 + d. t=3: 0.5 > 0 + d. t=4: 0 > 0? no. t=5: 0 > 1? no. t=6: 1 > 0.1 + d.
    np.testing.assert_array_equal(
        np.asarray(kf.keyframe_mask(th, 0.2)), [False, False, True, True, False, False, True, False]
    )
    # A larger threshold keeps only the drops above it (0.5 at t=2 and t=3, 0.9 at t=6).
    np.testing.assert_array_equal(
        np.asarray(kf.keyframe_mask(th, 0.6)), [False, False, False, False, False, False, True, False]
    )
    # A peak (rise then fall) is a key frame; a valley is not.
    np.testing.assert_array_equal(np.asarray(kf.keyframe_mask(jnp.array([0.0, 1.0, 0.0]), 0.5)), [False, True, False])
    np.testing.assert_array_equal(np.asarray(kf.keyframe_mask(jnp.array([1.0, 0.0, 1.0]), 0.5)), [False, False, False])


def test_keyframe_mask_vmaps_and_jits():
    th = jnp.stack([jnp.array([0.0, 1.0, 0.0, 1.0]), jnp.array([0.0, 0.0, 0.0, 0.0])])
    out = jax.vmap(kf.keyframe_mask, in_axes=(0, None))(th, 0.1)
    np.testing.assert_array_equal(np.asarray(out), [[False, True, False, False], [False, False, False, False]])


def test_rate_drop_matches_the_inequality():
    th = np.array([0.0, 1.0, 2.0, 2.5, 2.5, 2.5, 3.5, 3.6])
    np.testing.assert_allclose(kf.rate_drop(th), [0, 0, 0.5, 0.5, 0, -1.0, 0.9, 0])


def test_select_keyframes_keeps_ends_thins_by_strength_and_spacing():
    # Rate drops at frames 10 (by 0.2), 13 (by 0.8) and 30 (by 1.0).
    slope = np.zeros(40)
    slope[:10] = 1.0  # rising until frame 10 ...
    slope[10:13] = 0.8  # ... small drop of rate at 10 ...
    slope[13:30] = 0.0  # ... big drop at 13 ...
    slope[30:] = -1.0  # ... and a drop at 30
    th = np.concatenate([[0.0], np.cumsum(slope[:-1])])
    keys = kf.select_keyframes(th, delta_angle=0.1, smooth=0.0, min_spacing=5)
    assert keys.tolist() == [0, 13, 30, 39]
    keys = kf.select_keyframes(th, delta_angle=0.1, smooth=0.0, min_spacing=2)
    assert keys.tolist() == [0, 10, 13, 30, 39]
    assert kf.select_keyframes(np.arange(10.0), smooth=0.0).tolist() == [0, 9]
    with pytest.raises(ValueError, match="NaN"):
        kf.select_keyframes(np.array([0.0, np.nan, 1.0]))


def test_mean_joint_angle_hand_values():
    L = 2.0  # roots at +-0.6 on the body axis
    # Frame 0: every foot straight under its root at distance 1 (straight legs: kappa 0).
    # Frame 1: fore feet at distance 1 / 2 (kappa = 2 acos(1/2) = 2 pi / 3), hind feet unchanged.
    feet = np.array(
        [
            [[0.6, -1.0], [0.6, -1.0], [-0.6, -1.0], [-0.6, -1.0]],
            [[0.6, -0.5], [0.6, -0.5], [-0.6, -1.0], [-0.6, -1.0]],
        ]
    )
    th = kf.mean_joint_angle(feet, L)
    np.testing.assert_allclose(th, [0.0, 0.5 * (2 * np.pi / 3)])
    # A foot swung about its root at the same distance keeps its flexion.
    swung = feet.copy()
    swung[1, 2] = [-0.6 + np.sin(0.4), -np.cos(0.4)]
    np.testing.assert_allclose(kf.mean_joint_angle(swung, L), th)


def test_backflip_keyframes_near_crouch_takeoff_flight_and_landing():
    from vian_jax.examples import example_truth, load_example
    from vian_jax.motion.keypoints import body_frame

    truth = example_truth("backflip")
    ev = truth["events_s"]
    track = body_frame(load_example("backflip"))
    fps = track.fps
    theta = kf.mean_joint_angle(track.feet, track.body_length)
    keys = kf.select_keyframes(
        theta, delta_angle=kf.DEFAULT_DELTA_ANGLE_S2 / fps**2, smooth=kf.DEFAULT_SMOOTH_S * fps, min_spacing=6
    )
    t = keys / fps
    assert keys[0] == 0 and keys[-1] == track.feet.shape[0] - 1
    assert 3 <= len(keys) - 2 <= 8, t
    inner = t[1:-1]

    def near(x, tol):
        return np.min(np.abs(inner - x)) <= tol

    # Crouch: a key frame while the dog crouches (before it leaves the ground).
    assert np.any((inner >= ev["crouch_start"]) & (inner < ev["takeoff"])), t
    # Take-off and landing: within 0.15 s.
    assert near(ev["takeoff"], 0.15), t
    assert near(ev["hind_touchdown"], 0.15) or near(ev["front_touchdown"], 0.15), t
    # Apex / rotation: a key frame in the air, away from take-off and touch-down.
    assert np.any((inner > ev["takeoff"] + 0.05) & (inner < ev["hind_touchdown"] - 0.05)), t
    # Nothing while the dog stands still before the crouch.
    assert not np.any((inner > 0.1) & (inner < ev["crouch_start"])), t
