"""Motion adaptor (vian_jax.motion.reference): paper equations on hand values, the pipeline on the built-in
clips against the generator's truth, the raw ("RL") variant, aperiodic clips, save/load and the CLI."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from vian_jax.examples import example_truth, load_example
from vian_jax.motion import reference as R, reference_cli
from vian_jax.motion.keypoints import body_frame
from vian_jax.motion.period import PeriodError

GAITS = ("horse_walk", "dog_trot")


def _circ(a, b):
    """Circular distance between phases (cycles)."""
    d = np.mod(np.asarray(a) - np.asarray(b), 1.0)
    return np.minimum(d, 1.0 - d)


# --------------------------------------------------------------------------------------------- #
# Paper equations on hand-computed values


def test_scale_to_robot_hand_values():
    S = np.array([[0.0, 1.0], [2.0, -1.0], [4.0, 0.0]])
    f = R.scale_to_robot(S, (0.2, 0.07))
    # x: range 4 -> factor 0.05; z: range 2 -> factor 0.035.
    np.testing.assert_allclose(f, [[0.0, 0.035], [0.1, -0.035], [0.2, 0.0]])
    # Per foot and axis: (T, 4, 2), each foot scaled by its own range.
    S4 = np.stack([S * (k + 1) for k in range(4)], axis=1)
    f4 = R.scale_to_robot(S4, (0.2, 0.07))
    for k in range(4):
        np.testing.assert_allclose(f4[:, k], f)
    np.testing.assert_allclose(np.ptp(f4, axis=0), np.broadcast_to([0.2, 0.07], (4, 2)))
    with pytest.raises(R.ReferenceBuildError, match="zero range"):
        R.scale_to_robot(np.ones((5, 2)), (0.2, 0.07))


def test_contact_from_height_hand_values():
    z = np.array([0.0, 0.005, 0.01, 0.05, 0.1, 0.009])
    d, line = R.contact_from_height(z, 0.1)
    assert line == pytest.approx(0.01)
    np.testing.assert_array_equal(d, [1, 1, 1, 0, 0, 1])
    # Per foot: the line uses each foot's own extremes.
    z2 = np.stack([z, 2.0 + 10.0 * z], axis=1)
    d2, line2 = R.contact_from_height(z2, 0.5)
    np.testing.assert_allclose(line2, [0.05, 2.5])
    np.testing.assert_array_equal(d2[:, 0], d2[:, 1])


def test_foot_velocity_central_differences():
    f = np.array([0.0, 1.0, 0.0, -1.0])
    np.testing.assert_allclose(R.foot_velocity(f, 0.5, periodic=True), [2.0, 0.0, -2.0, 0.0])
    np.testing.assert_allclose(R.foot_velocity(f, 0.5, periodic=False), [2.0, 0.0, -2.0, -2.0])


def test_fold_cycles_averages_over_cycles_at_each_phase():
    p, T, n = 23.7, 200, 50
    t = np.arange(T, dtype=np.float64)
    y = np.sin(2 * np.pi * t / p)
    mean, std, count = R.fold_cycles(y, p, n)
    np.testing.assert_allclose(mean, np.sin(2 * np.pi * np.arange(n) / n), atol=1e-4)
    assert std.max() < 1e-4
    assert set(count.tolist()) <= {8, 9} and count[0] == 9  # phase 0 at frames 0, 23.7, ..., 189.6
    # Phase origin t0: the grid starts a quarter cycle later.
    shifted, _, _ = R.fold_cycles(y, p, n, t0=p / 4)
    np.testing.assert_allclose(shifted, np.cos(2 * np.pi * np.arange(n) / n), atol=1e-4)
    # Noise averages out: the std across cycles is the noise level.
    rng = np.random.default_rng(0)
    noisy_mean, noisy_std, _ = R.fold_cycles(y + 0.1 * rng.normal(size=T), p, n)
    assert 0.05 < noisy_std.mean() < 0.15
    assert np.abs(noisy_mean - mean).max() < 0.15


def test_stance_onsets_and_footfall_order():
    n = 10
    z = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 0.5])[:, None]
    contact, line = R.contact_from_height(z, 0.1)
    onset = R.stance_onsets(contact, z, line)
    # Height 0.5 at sample 9, 0 at sample 0: crosses the line 0.1 at 9 + 0.8 -> phase 0.98.
    assert onset[0] == pytest.approx(0.98)
    assert np.isnan(R.stance_onsets(np.ones((n, 1)), np.zeros((n, 1)), np.zeros(1))[0])
    assert R.footfall_order(np.array([0.0, 0.5, 0.75, 0.25])) == ("FR", "RL", "FL", "RR")
    assert R.footfall_order(np.array([0.0, 0.5, 0.52, 0.98])) == ("FR+RL", "FL+RR")
    assert R.footfall_order(np.array([0.0, 0.5, 0.0, 0.5])) == ("FR+RR", "FL+RL")
    assert R.footfall_order(np.array([0.0, np.nan, 0.5, 0.25])) == ("FR", "RL", "RR", "FL?")


def test_gait_summary_of_the_sine_reference():
    ref = R.sine_reference(n=50, duty=0.6, phase_offsets=(0.0, 0.5, 0.5, 0.0))
    g = R.gait_summary(ref)
    np.testing.assert_allclose(g.duty, 0.6)
    np.testing.assert_allclose(g.offsets, [0.0, 0.5, 0.5, 0.0], atol=1e-9)
    assert g.order == ("FR+RL", "FL+RR")
    assert "footfall order FR+RL -> FL+RR" in str(g)


# --------------------------------------------------------------------------------------------- #
# The pipeline on the built-in clips


@pytest.fixture(scope="module")
def built():
    out = {}
    for name in GAITS:
        kp = load_example(name)
        out[name] = {
            "kp": kp,
            "x11": R.build_reference(kp, return_details=True),
            "raw": R.build_reference(kp, use_x11=False, return_details=True),
        }
    return out


def _rule_on_clean_heights(name: str, gamma: float = R.DEFAULT_GAMMA) -> np.ndarray:
    """The paper's contact rule applied to the generator's clean foot heights (folded at the true period)."""
    from vian_jax.examples.generate import simulate

    clip = simulate(name)
    truth = example_truth(name)
    folded, _, _ = R.fold_cycles(clip.world[:, 2:, 2], truth["period_frames"], R.DEFAULT_GRID)
    d, _ = R.contact_from_height(folded, gamma)
    return d.mean(axis=0)


def _speed_rule_on_clean_world(name: str) -> np.ndarray:
    """The speed contact rule applied frame by frame to the generator's clean 3D feet, as the mocap
    truth applies it (`mocap_truth`): stance while a foot's forward speed is below 0.3 of the body's
    mean speed (central differences on the frames)."""
    from vian_jax.examples.generate import simulate

    w = simulate(name).world
    body = 0.5 * (w[:, 0, 0] + w[:, 1, 0])
    speed = abs(body[-1] - body[0]) / (len(body) - 1)
    return (np.abs(np.gradient(w[:, 2:, 0], axis=0)) < 0.3 * speed).mean(axis=0)


@pytest.mark.parametrize("name", GAITS)
def test_pipeline_recovers_the_generators_gait(built, name):
    truth = example_truth(name)
    ref, details = built[name]["x11"]
    g = R.gait_summary(ref)
    feet = R.FOOT_NAMES
    # Period within 3 %.
    assert float(ref.period) == pytest.approx(truth["period_s"], rel=0.03)
    assert details.period.frames == pytest.approx(truth["period_frames"], rel=0.03)
    # Phase offsets within 0.05 cycle, footfall order right.
    true_off = np.array([truth["phase_offsets"][f] for f in feet])
    assert _circ(g.offsets, true_off).max() < 0.05, (g.offsets, true_off)
    expected_order = {"horse_walk": ("FR", "RL", "FL", "RR"), "dog_trot": ("FR+RL", "FL+RR")}[name]
    assert g.order == expected_order
    # Duty factor: both rules count the slow start and end of a swing (below 0.3 of the body's speed,
    # or below gamma of the lift) as stance, so they read higher than the generator's true duty
    # factor; the pipeline (2D track, X-11, fold) reproduces each rule applied to the clean 3D motion.
    true_duty = np.array([truth["duty_factor"][f] for f in feet])
    # The horse is filmed at 30 fps: the 5-frame velocity fit spans 0.16 cycle and shortens the stance by ~0.04.
    np.testing.assert_allclose(g.duty, _speed_rule_on_clean_world(name), atol={"horse_walk": 0.06, "dog_trot": 0.03}[name])
    assert np.all(g.duty - true_duty > -0.02) and np.all(g.duty - true_duty < 0.14), (g.duty, true_duty)
    g_h = R.gait_summary(R.build_reference(built[name]["kp"], contact="height"))
    np.testing.assert_allclose(g_h.duty, _rule_on_clean_heights(name), atol=0.03)
    assert np.all(g_h.duty - true_duty > -0.02) and np.all(g_h.duty - true_duty < 0.1), (g_h.duty, true_duty)


@pytest.mark.parametrize("name", GAITS)
def test_gait_reference_arrays_follow_the_contract(built, name):
    ref, details = built[name]["x11"]
    n = R.DEFAULT_GRID
    assert ref.periodic and ref.n == n
    assert ref.foot.shape == (n, 4, 2) and ref.foot_vel.shape == (n, 4, 2)
    assert ref.contact.shape == (n, 4) and ref.beta.shape == (n,) and ref.keyframes.shape == (0,)
    foot = np.asarray(ref.foot, dtype=np.float64)
    np.testing.assert_allclose(foot[..., 0].mean(axis=0), 0.0, atol=1e-6)
    np.testing.assert_allclose(foot[..., 1].min(axis=0), 0.0, atol=1e-7)
    # Folding averages cycles: the range stays just under X_lim (the time series' range is X_lim).
    rng = np.ptp(foot, axis=0)
    assert np.all(rng[:, 0] <= 0.2 * 1.002) and np.all(rng[:, 0] > 0.18)  # the spline may overshoot between frames
    assert np.all(rng[:, 1] <= 0.07 + 1e-6) and np.all(rng[:, 1] > 0.06)
    np.testing.assert_allclose(np.ptp(details.scaled, axis=0), np.broadcast_to([0.2, 0.07], (4, 2)), rtol=1e-9)
    assert set(np.unique(np.asarray(ref.contact)).tolist()) == {0.0, 1.0}
    # Velocity: periodic central differences of the folded trajectory.
    dt = float(ref.period) / n
    v = (np.roll(foot, -1, 0) - np.roll(foot, 1, 0)) / (2 * dt)
    np.testing.assert_allclose(np.asarray(ref.foot_vel), v, rtol=1e-4, atol=1e-5)
    assert float(np.abs(np.mean(ref.beta))) < 1e-6
    # Phase 0 is FR's touch-down: FR is in stance at the first sample and in swing at the last.
    assert float(ref.contact[0, 0]) == 1.0 and float(ref.contact[-1, 0]) == 0.0
    meta = dict(ref.meta)
    assert list(ref.meta) == sorted(ref.meta)
    for key in ("source", "mapping", "period_frames", "period_s", "stride_range", "lift_range", "gamma", "delta",
                "grid", "x11_seasonal_ma", "x11_trend_ma", "x11_P", "frame", "variant"):
        assert key in meta, key
    assert meta["source"].endswith(f"{name}.csv") and meta["variant"] == "x11" and meta["mapping"].startswith("vian")
    # Details for the figures.
    T = details.t.size
    for arr in (details.raw, details.trend, details.seasonal, details.irregular, details.scaled):
        assert arr.shape == (T, 4, 2)
    assert details.contact.shape == (T, 4) and details.phase.shape == (T,)
    # sample() works on it under jit.
    out = jax.jit(lambda ph: R.sample(ref, ph))(0.25)
    assert out["foot"].shape == (4, 2) and out["contact"].shape == (4,)


@pytest.mark.parametrize("name", GAITS)
def test_raw_variant_differs_and_is_noisier(built, name):
    ref_x, det_x = built[name]["x11"]
    ref_r, det_r = built[name]["raw"]
    assert dict(ref_r.meta)["variant"] == "raw" and dict(ref_r.meta)["x11_P"] == "-"
    assert det_r.trend is None and det_r.seasonal is None
    # Same period, same scaling rule, but different trajectories.
    assert float(ref_r.period) == float(ref_x.period)
    assert float(np.abs(np.asarray(ref_r.foot) - np.asarray(ref_x.foot)).max()) > 1e-3
    # Cycle-to-cycle spread of the scaled pattern: X-11's seasonal repeats, raw keypoints do not.
    assert det_r.cycle_std.mean() > 3.0 * det_x.cycle_std.mean(), (det_r.cycle_std.mean(), det_x.cycle_std.mean())


def test_level_and_body_frames_and_given_period(built):
    kp = built["horse_walk"]["kp"]
    truth = example_truth("horse_walk")
    ref = R.build_reference(kp, use_x11=False, period=truth["period_s"], contact="height")
    assert float(ref.period) == pytest.approx(truth["period_s"], rel=1e-6)
    assert dict(ref.meta)["period_given"] == "True"
    # The paper's literal body frame (rotated by beta) tilts the ground with the head carriage: the
    # stance feet no longer sit at a constant height, and the contact reference loses most of the stance.
    body = R.build_reference(kp, use_x11=False, period=truth["period_s"], frame="body", contact="height")
    assert dict(body.meta)["frame"] == "body"
    assert float(np.mean(body.contact)) < float(np.mean(ref.contact)) - 0.2
    with pytest.raises(ValueError, match="frame = 'world'"):
        R.build_reference(kp, frame="world")


def test_build_reference_errors_name_the_file():
    track = body_frame(load_example("dog_trot"))
    short = dataclasses.replace(
        track, beta=track.beta[:60], feet=track.feet[:60], t=track.t[:60], origin=track.origin[:60]
    )
    with pytest.raises(PeriodError, match=r"dog_trot\.csv: the clip holds 2\.\d+ gait cycles"):
        R.build_reference(short)
    with pytest.raises(PeriodError, match=r"dog_trot\.csv: period 2\.0 s = 120\.00 frames gives 1\.99 cycles"):
        R.build_reference(track, period=2.0)
    with pytest.raises(TypeError, match="Keypoints or BodyTrack"):
        R.build_reference(np.zeros((10, 4, 2)))


def test_missing_feet_are_filled_and_missing_bodies_cut_with_a_warning():
    track = body_frame(load_example("dog_trot"))
    feet = track.feet.copy()
    feet[:5, 2] = np.nan
    gappy = dataclasses.replace(track, feet=feet)
    with pytest.warns(UserWarning, match=r"feet missing in 1% of the foot samples \(FR 0%, FL 0%, RR 2%, RL 0%\); filled"):
        ref = R.build_reference(gappy, use_x11=False)
    assert dict(ref.meta)["frames"] == "0..239" and dict(ref.meta)["filled_fraction"] == f"{5 / 960:.4g}"
    beta = track.beta.copy()
    beta[:40] = np.nan  # head or rump lost at the start: those frames go
    with pytest.warns(UserWarning, match=r"head or rump missing in 40 of 240 frames; using the longest span with both, frames 40\.\.239"):
        ref = R.build_reference(dataclasses.replace(track, beta=beta), use_x11=False)
    assert dict(ref.meta)["frames"] == "40..239"


# --------------------------------------------------------------------------------------------- #
# Aperiodic (backflip)


@pytest.fixture(scope="module")
def flip():
    return R.build_aperiodic_reference(load_example("backflip"), return_details=True)


def test_aperiodic_reference_of_the_backflip(flip):
    ref, details = flip
    truth = example_truth("backflip")
    T = truth["n_frames"]
    assert not ref.periodic and ref.n == T
    assert float(ref.period) == pytest.approx((T - 1) / truth["fps"], rel=1e-6)
    assert float(ref.dt) == pytest.approx(1.0 / truth["fps"], rel=1e-5)
    beta = np.asarray(ref.beta)
    assert beta[0] == 0.0
    assert beta[-1] == pytest.approx(truth["beta_end_rad"] - truth["beta_start_rad"], abs=0.15)
    keys = np.asarray(ref.keyframes)
    assert keys[0] == 0 and keys[-1] == T - 1 and np.all(np.diff(keys) > 0)
    np.testing.assert_array_equal(keys, details.keyframe_frames)
    np.testing.assert_array_equal(
        keys, np.array([int(k) for k in dict(ref.meta)["keyframe_frames"].split(",")])
    )
    duty = np.asarray(ref.contact).mean(axis=0)
    true = np.array([truth["contact_fraction"][f] for f in R.FOOT_NAMES])
    np.testing.assert_allclose(duty, true, atol=0.08)
    foot = np.asarray(ref.foot, dtype=np.float64)
    np.testing.assert_allclose(np.ptp(foot, axis=0), np.broadcast_to([0.2, 0.07], (4, 2)), rtol=1e-5)
    np.testing.assert_allclose(foot[..., 1].min(axis=0), 0.0, atol=1e-7)
    np.testing.assert_allclose(
        np.asarray(ref.foot_vel), np.gradient(foot, float(ref.dt), axis=0), rtol=1e-4, atol=1e-5
    )
    out = R.sample(ref, 1.5)  # clipped to the end
    np.testing.assert_allclose(np.asarray(out["beta"]), beta[-1], rtol=1e-6)


def test_aperiodic_grid_resamples_and_maps_keyframes():
    kp = load_example("backflip")
    ref = R.build_aperiodic_reference(kp, grid=90)
    full = R.build_aperiodic_reference(kp)
    assert ref.n == 90 and float(ref.period) == pytest.approx(float(full.period))
    T = full.n
    expected = np.unique(np.round(np.asarray(full.keyframes) * 89 / (T - 1)).astype(int))
    np.testing.assert_array_equal(np.asarray(ref.keyframes), expected)
    np.testing.assert_allclose(float(ref.beta[-1]), float(full.beta[-1]), atol=1e-5)


# --------------------------------------------------------------------------------------------- #
# Save / load


def test_save_load_round_trip(tmp_path, flip):
    for ref in (R.sine_reference(), flip[0]):
        path = R.save_reference(ref, tmp_path / f"ref_{ref.periodic}")
        assert path.suffix == ".npz"
        back = R.load_reference(path)
        assert back.periodic == ref.periodic and back.meta == ref.meta
        for name in ("foot", "contact", "foot_vel", "beta", "period", "keyframes"):
            np.testing.assert_array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(ref, name)))
        assert back.keyframes.dtype == np.int32


def _fields(ref):
    return {
        "format_version": np.asarray(R.FORMAT_VERSION),
        "foot": np.asarray(ref.foot),
        "contact": np.asarray(ref.contact),
        "foot_vel": np.asarray(ref.foot_vel),
        "beta": np.asarray(ref.beta),
        "period": np.asarray(ref.period),
        "keyframes": np.asarray(ref.keyframes),
        "periodic": np.asarray(True),
        "meta": np.array([list(kv) for kv in ref.meta], dtype=str),
    }


def test_load_reference_errors_name_the_file_and_field(tmp_path):
    ref = R.sine_reference()
    good = _fields(ref)
    p = tmp_path / "old.npz"
    np.savez(p, **{**good, "format_version": np.asarray(R.FORMAT_VERSION + 1)})
    with pytest.raises(R.ReferenceFileError, match=rf"old\.npz: field 'format_version' is {R.FORMAT_VERSION + 1}; expected {R.FORMAT_VERSION}"):
        R.load_reference(p)
    p = tmp_path / "nocontact.npz"
    np.savez(p, **{k: v for k, v in good.items() if k != "contact"})
    with pytest.raises(R.ReferenceFileError, match=r"nocontact\.npz: field 'contact' is missing; expected \(50, 4\)"):
        R.load_reference(p)
    p = tmp_path / "nover.npz"
    np.savez(p, **{k: v for k, v in good.items() if k != "format_version"})
    with pytest.raises(R.ReferenceFileError, match=r"nover\.npz: field 'format_version' is missing"):
        R.load_reference(p)
    p = tmp_path / "shape.npz"
    np.savez(p, **{**good, "foot_vel": good["foot_vel"][:10]})
    with pytest.raises(R.ReferenceFileError, match=r"shape\.npz: field 'foot_vel' has shape \(10, 4, 2\); expected \(50, 4, 2\)"):
        R.load_reference(p)
    p = tmp_path / "keys.npz"
    np.savez(p, **{**good, "keyframes": np.array([0, 99], dtype=np.int32)})
    with pytest.raises(R.ReferenceFileError, match=r"keys\.npz: field 'keyframes'"):
        R.load_reference(p)
    p = tmp_path / "junk.npz"
    p.write_text("not a zip")
    with pytest.raises(R.ReferenceFileError, match=r"junk\.npz: cannot read as \.npz"):
        R.load_reference(p)
    with pytest.raises(R.ReferenceFileError, match="no such reference file"):
        R.load_reference(tmp_path / "none.npz")


# --------------------------------------------------------------------------------------------- #
# Command line


@pytest.mark.parametrize(
    "name, figures",
    [
        ("horse_walk", {"decomposition_x", "decomposition_z", "cycle", "gait", "contact", "motion"}),
        ("dog_trot", {"decomposition_x", "decomposition_z", "cycle", "gait", "contact", "motion"}),
        ("backflip", {"keyframes", "contact", "motion"}),
    ],
)
def test_cli_writes_reference_and_figures(tmp_path, capsys, name, figures):
    out = tmp_path / f"{name}.npz"
    figdir = tmp_path / "fig"
    assert reference_cli.main([name, "--out", str(out), "--figures", str(figdir)]) == 0
    text = capsys.readouterr().out
    ref = R.load_reference(out)
    assert {p.stem for p in figdir.glob("*.png")} == figures
    for p in figdir.glob("*.png"):
        assert p.stat().st_size > 20_000
    if name == "backflip":
        assert not ref.periodic and "key frames at samples" in text
    else:
        assert ref.periodic and "period" in text and "duty factor" in text and "footfall order" in text
        truth = example_truth(name)
        assert float(ref.period) == pytest.approx(truth["period_s"], rel=0.03)


def test_cli_raw_variant_and_errors(tmp_path, capsys):
    out = tmp_path / "raw.npz"
    assert reference_cli.main(["dog_trot", "--no-x11", "--out", str(out), "--figures", str(tmp_path / "f")]) == 0
    assert dict(R.load_reference(out).meta)["variant"] == "raw"
    assert {p.stem for p in (tmp_path / "f").glob("*.png")} == {"cycle", "gait", "contact", "motion"}
    assert reference_cli.main([str(tmp_path / "nothing.csv"), "--out", str(out)]) == 2
    assert "no such file, and not a built-in clip" in capsys.readouterr().err
