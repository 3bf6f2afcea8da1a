"""Gait period (paper: mean peak distance), its autocorrelation cross-check, and the integer-period
resampling around X-11 (vian_jax.motion.period)."""

from __future__ import annotations

import numpy as np
import pytest

from vian_jax.motion import period as P


def _bumps(n: int, centres, width: float = 1.5) -> np.ndarray:
    t = np.arange(n, dtype=np.float64)
    return sum(np.exp(-0.5 * ((t - c) / width) ** 2) for c in centres)


def test_peak_distance_period_is_the_mean_peak_distance_pooled_over_series():
    # Hand-made: peaks at 10, 30, 52, 70 (intervals 20, 22, 18) and at 5, 26, 47 (21, 21).
    a = _bumps(90, [10, 30, 52, 70])
    b = _bumps(90, [5, 26, 47])
    res = P.peak_distance_period(np.stack([a, b], axis=1), smooth=1)
    assert [p.tolist() for p in res.peaks] == [[10, 30, 52, 70], [5, 26, 47]]
    assert res.n_intervals == 5
    assert res.period == pytest.approx((20 + 22 + 18 + 21 + 21) / 5)
    ints = np.array([20, 22, 18, 21, 21.0])
    assert res.interval_cv == pytest.approx(ints.std() / ints.mean())
    assert res.median == pytest.approx(21.0)
    np.testing.assert_allclose(res.times[0], [10, 30, 52, 70], atol=0.01)  # symmetric bumps


def test_peak_distance_period_is_sub_frame_and_uses_every_finite_run():
    # Peaks at 10.4, 30.4, 50.4 and (after a gap) 110.4, 130.4: intervals 20 inside runs only.
    y = _bumps(150, [10.4, 30.4, 50.4, 110.4, 130.4], width=3.0)
    y[70:90] = np.nan
    res = P.peak_distance_period(y, smooth=1)
    assert res.n_intervals == 3
    assert res.period == pytest.approx(20.0, abs=0.05)
    np.testing.assert_allclose(res.times[0], [10.4, 30.4, 50.4, 110.4, 130.4], atol=0.1)


def test_find_cycle_peaks_ignores_small_ripples_and_trends():
    t = np.arange(200.0)
    y = _bumps(200, [20, 60, 100, 140, 180], width=3.0) + 0.005 * t + 0.05 * np.sin(t * 1.7)
    assert P.find_cycle_peaks(y).tolist() == [20, 60, 100, 140, 180]


def test_autocorr_period_of_a_sine_and_a_sawtooth():
    t = np.arange(300.0)
    assert P.autocorr_period(np.sin(2 * np.pi * t / 23.7)) == pytest.approx(23.7, rel=0.01)
    saw = np.mod(t / 31.5, 1.0)
    assert P.autocorr_period(np.stack([saw, np.roll(saw, 7)], 1)) == pytest.approx(31.5, rel=0.02)
    assert np.isnan(P.autocorr_period(t))  # a straight line detrends to zero: no period
    r = P.autocorrelation(np.sin(2 * np.pi * t / 20))
    assert r[0] == pytest.approx(1.0) and r[10] < -0.9


def test_estimate_period_on_a_clean_gait_like_signal():
    rng = np.random.default_rng(0)
    t = np.arange(240.0)
    p = 25.2
    series = np.stack([np.sin(2 * np.pi * (t / p - o)) for o in (0.0, 0.5, 0.5, 0.0)], 1)
    series += 0.05 * rng.normal(size=series.shape)
    est = P.estimate_period(series, 60.0, source="clip.csv")
    assert est.frames == pytest.approx(p, rel=0.01)
    assert est.seconds == pytest.approx(p / 60.0, rel=0.01)
    assert est.acf_frames == pytest.approx(p, rel=0.01)
    assert est.n_cycles == pytest.approx(239 / est.frames)


def test_estimate_period_refuses_too_few_cycles():
    t = np.arange(60.0)
    with pytest.raises(P.PeriodError, match=r"short\.csv: the clip holds 2\.\d+ gait cycles.*at least 3"):
        P.estimate_period(np.sin(2 * np.pi * t / 25.0), 30.0, source="short.csv")


def test_estimate_period_refuses_a_signal_that_does_not_repeat():
    # Bumps at random times (exponential intervals, CV ~1): no period; the error lists the
    # candidates and the period= to pass.
    rng = np.random.default_rng(1)
    y = _bumps(400, np.cumsum(rng.exponential(25.0, 15)), width=2.0)
    with pytest.raises(P.PeriodError, match=r"odd\.csv: .*candidates \[frames\]: fold .*pass period=[\d.]+ \(seconds\)"):
        P.estimate_period(y, 30.0, source="odd.csv")


def test_estimate_period_refuses_alternating_cycles():
    # Bumps every 20 frames, every other one smaller: the peaks (and the autocorrelation) say 20
    # frames, but the signal repeats every 40 frames; the fold sees it, and the error offers both.
    big = _bumps(400, np.arange(10, 400, 40), width=3.0)
    small = 0.7 * _bumps(400, np.arange(30, 400, 40), width=3.0)
    y = big + small
    assert P.peak_distance_period(y).period == pytest.approx(20.0)
    with pytest.raises(P.PeriodError, match=r"two\.csv: alternate cycles differ.*period=0\.66\d+ .*period=1\.33\d"):
        P.estimate_period(y, 30.0, source="two.csv")


def _varying_gait(T: int, period: float, drift: float, noise: float, seed: int = 0) -> tuple[np.ndarray, float]:
    """Four feet x two axes of a gait whose period drifts by +-``drift`` (slowly, as a real animal's
    strides vary), with white noise; returns (series (T, 8), mean period [frames])."""
    rng = np.random.default_rng(seed)
    t = np.arange(T, dtype=np.float64)
    inst = period * (1.0 + drift * np.sin(2 * np.pi * t / (2.7 * period) + 0.3))
    phase = np.cumsum(1.0 / inst)
    cols = []
    for off in (0.0, 0.5, 0.75, 0.25):
        ph = 2 * np.pi * (phase - off)
        cols += [np.sin(ph) + 0.3 * np.sin(2 * ph), np.maximum(np.sin(ph + 1.0), 0.0) ** 2]
    y = np.stack(cols, 1) + noise * rng.normal(size=(T, 8))
    return y, (T - 1) / (phase[-1] - phase[0])


def test_estimate_period_accepts_stride_to_stride_variation():
    # The cycle length swinging by +-20 % within three cycles, and noise: the peak intervals scatter
    # (CV > 0.1), the estimates agree on the mean cycle to 3 %. (Real strides: tests/test_gait_real.py.)
    y, mean_period = _varying_gait(260, 43.0, 0.2, 0.15)
    est = P.estimate_period(y, 60.0, source="dog.csv")
    assert est.frames == pytest.approx(mean_period, rel=0.03)
    assert est.interval_cv > 0.1 and est.confidence > 0.5
    assert set(est.candidates()) == {"fold", "peak_mean", "peak_median", "autocorrelation"}
    assert "peak_median" in est.supported_by


def test_estimate_period_uses_every_finite_run():
    # 40 % of the samples missing in runs of 5-25 frames, per column: the period from all runs.
    rng = np.random.default_rng(2)
    y, mean_period = _varying_gait(445, 31.5, 0.0, 0.1)
    for j in range(y.shape[1]):
        while np.isnan(y[:, j]).mean() < 0.4:
            a = int(rng.integers(0, 440))
            y[a : a + int(rng.integers(5, 26)), j] = np.nan
    assert not np.isfinite(y).all(axis=1).any() or P.finite_runs(np.isfinite(y).all(axis=1), 64) == []
    est = P.estimate_period(y, 30.0)
    assert est.frames == pytest.approx(mean_period, rel=0.01)
    assert est.n_intervals > 10


def test_autocorrelation_does_not_read_a_multiple_on_a_long_steady_clip():
    # The generated horse walk at 3,600 frames (two minutes at 30 fps): the highest autocorrelation
    # peak may sit at two periods; the first peak nearly as high is the period.
    import dataclasses

    from vian_jax.examples import generate as G

    p = dataclasses.replace(G.GAITS["horse_walk"], duration_s=3600 / 30)
    world, _, _ = G.gait_kinematics(p)
    img = G.project(world, p.camera, p.facing, p.fps)
    origin_x = 0.5 * (img[:, 0, 0] + img[:, 1, 0])
    y = np.concatenate([img[:, 2:, 0] - origin_x[:, None], img[:, 2:, 1]], axis=1)
    truth = p.period_s * p.fps
    assert P.autocorr_period(y) == pytest.approx(truth, rel=0.01)
    assert P.estimate_period(y, p.fps).frames == pytest.approx(truth, rel=0.005)


def test_fold_coherence_of_a_repeating_series_and_of_noise():
    t = np.arange(600.0)
    y = np.sin(2 * np.pi * t / 24.0) + 0.5 * np.sin(4 * np.pi * t / 24.0)
    assert P.fold_coherence(y, 24.0) > 0.97
    assert P.fold_coherence(y, 17.0) < 0.2
    noise = np.random.default_rng(0).normal(size=(600, 4))
    assert abs(P.fold_coherence(noise, 24.0)) < 0.05  # chance-corrected: about 0 for noise
    p, s = P.fold_period(y, 15.0, 60.0)  # the period, not its multiples 48 or 72/...
    assert p == pytest.approx(24.0, rel=0.003) and s > 0.98


def test_finite_runs():
    m = np.array([1, 1, 0, 1, 1, 1, 0, 0, 1], dtype=bool)
    assert P.finite_runs(m) == [(0, 2), (3, 6), (8, 9)]
    assert P.finite_runs(m, 2) == [(0, 2), (3, 6)]


def test_estimate_period_refuses_flat_or_bad_input():
    with pytest.raises(P.PeriodError, match="flat.csv: too few peaks"):
        P.estimate_period(np.zeros((100, 2)), 30.0, source="flat.csv")
    with pytest.raises(P.PeriodError, match="nan.csv: foot trajectories contain no finite run"):
        P.estimate_period(np.full((100,), np.nan), 30.0, source="nan.csv")
    with pytest.raises(P.PeriodError, match="fps = 0"):
        P.estimate_period(np.zeros(100), 0.0)


def test_samples_per_cycle_rounds_up_with_a_floor_of_eight():
    assert P.samples_per_cycle(25.2) == 26
    assert P.samples_per_cycle(31.0) == 31
    assert P.samples_per_cycle(5.5) == 8
    assert P.samples_per_cycle(5.5, min_samples=4) == 6
    with pytest.raises(ValueError):
        P.samples_per_cycle(0.0)


def test_resample_gives_an_integer_period_and_round_trips_a_smooth_signal():
    T, p = 200, 23.7
    t = np.arange(T, dtype=np.float64)
    y = np.stack([np.sin(2 * np.pi * t / p), 0.5 * np.cos(2 * np.pi * t / p) + 0.01 * t], 1)
    Pn = P.samples_per_cycle(p)
    y_res, t_res = P.resample_to_period(y, p, Pn)
    assert Pn == 24 and t_res[1] == pytest.approx(p / Pn) and t_res[-1] <= T - 1
    # One cycle is exactly Pn samples: the resampled sine repeats with lag Pn.
    np.testing.assert_allclose(y_res[Pn:, 0], y_res[:-Pn, 0], atol=1e-3)
    back = P.resample_from_period(y_res, p, Pn, T)
    assert back.shape == y.shape
    np.testing.assert_allclose(back[2:-2], y[2:-2], atol=1e-4)
    np.testing.assert_allclose(back, y, atol=2e-3)  # the last frame is extrapolated by < 1 step


def test_default_trend_ma_is_x11s_choice_for_its_native_periods():
    assert P.default_trend_ma(12) == 13 and P.default_trend_ma(4) == 5
    assert P.default_trend_ma(25) == 27 and P.default_trend_ma(26) == 27


def test_decompose_on_frames_separates_trend_and_seasonal():
    T, p = 240, 25.2
    t = np.arange(T, dtype=np.float64)
    season = np.sin(2 * np.pi * t / p) + 0.3 * np.sin(4 * np.pi * t / p + 0.4)
    trend = 0.02 * t + 0.5 * np.sin(2 * np.pi * t / 400.0)
    y = np.stack([trend + season, -trend + 2.0 * season], 1)
    dec = P.decompose_on_frames(y, p)
    assert dec.P == 26 and dec.trend_ma == 27
    for k, amp in ((0, 1.0), (1, 2.0)):
        err = dec.seasonal[p.__ceil__() : -p.__ceil__(), k] - amp * season[p.__ceil__() : -p.__ceil__()]
        assert np.abs(err).max() < 0.05 * amp
    # The components add up to the series (up to the spline round trip; the last frame is extrapolated).
    np.testing.assert_allclose((dec.trend + dec.seasonal + dec.irregular)[:-1], y[:-1], atol=1e-3)
    np.testing.assert_allclose(dec.trend + dec.seasonal + dec.irregular, y, atol=5e-3)
    np.testing.assert_allclose(dec.adjusted + dec.seasonal, dec.trend + dec.seasonal + dec.irregular, atol=1e-9)


def _stepping_feet(durations, duty: float = 0.6, lag: float = 0.5) -> np.ndarray:
    """(T, 2) forward positions of a fore and a hind foot relative to the body: back slowly in
    stance (``duty`` of each step), forward fast in swing, steps of ``durations`` frames; the hind
    foot ``lag`` of the first step later."""
    edges = np.concatenate([[0.0], np.cumsum(durations)])
    t = np.arange(int(edges[-1]), dtype=np.float64)
    cols = []
    for off in (0.0, lag * durations[0]):
        k = np.clip(np.searchsorted(edges, t - off, side="right") - 1, 0, len(durations) - 1)
        ph = np.clip((t - off - edges[k]) / np.asarray(durations)[k], 0.0, 1.0)
        cols.append(np.where(ph < duty, 1.0 - 2.0 * ph / duty, -1.0 + 2.0 * (ph - duty) / (1.0 - duty)))
    return np.stack(cols, 1)


def test_estimate_period_takes_clear_step_cycles_where_the_fold_is_irregular():
    # Steps of 28-52 frames (as the mouse on a beam slows and speeds up) and heights that are mostly
    # noise: the fold is refused (coherence < 0.3), the feet's step cycles are clear (CV < 0.3) and
    # give the period; pure noise has no clear step cycles: refused, the step cycles named, none proposed.
    rng = np.random.default_rng(1)
    durations = rng.uniform(28, 52, 12)
    x = _stepping_feet(durations)
    series = np.concatenate([x, np.random.default_rng(1).normal(size=x.shape)], 1)
    with pytest.raises(P.PeriodError, match=r"beam\.csv: the foot motion barely repeats"):
        P.estimate_period(series, 100.0, source="beam.csv")
    est = P.estimate_period(series, 100.0, source="beam.csv", forward=x)
    assert est.by_steps and est.supported_by[0] == "step_cycles"
    assert est.frames == est.step_frames == pytest.approx(np.median(durations), rel=0.05)
    noise = np.random.default_rng(5).normal(size=(400, 2))
    with pytest.raises(P.PeriodError, match=r"noise\.csv: .*the feet's step cycles: median [\d.]+ frames over \d+ steps .* not clear") as e:
        P.estimate_period(np.concatenate([noise, noise[::-1]], 1), 100.0, source="noise.csv", forward=noise)
    fold = float(str(e.value).split("a period of ")[1].split()[0])
    assert f"pass period={fold / 100:.4g} (seconds)" in str(e.value)
