"""vian_jax.motion.x11 without the X-13 binary: hand values of the filters, the nonlinear steps on small
arrays, properties at periods X-13 cannot run (P = 7, 17, 24), vmap / jit / float32, and input errors.

Float64 runs use ``jax.enable_x64(True)`` as a context manager, so the x64 flag does not leak into
other test modules (which run float32 MJX code in the same process).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vian_jax.motion import x11


def _series(n: int, period: int, seed: int, *, noise: float = 0.1, outliers: int = 0):
    """Trend + known zero-mean seasonal + Gaussian noise (+ outliers); returns (y, seasonal, trend)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    phase = 2 * np.pi * t / period
    seasonal = 5.0 * np.sin(phase) + 2.0 * np.cos(2 * phase + 0.3)
    trend = 50.0 + 0.05 * t + 3.0 * np.sin(t / (10.0 * period))
    y = trend + seasonal + rng.normal(0.0, noise, n)
    if outliers:  # well apart, 15 sigma, alternating sign
        idx = (np.arange(1, outliers + 1) * n) // (outliers + 1)
        y[idx] += 15.0 * noise * (-1.0) ** np.arange(outliers)
    return y, seasonal, trend


# ------------------------------------------------------------------------------------------------
# Hand values of the linear filters (spec sections 2, 3.1, 4)
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "length, half",
    [
        (5, [0.55944, 0.29371, -0.07343]),
        (7, [0.41259, 0.29371, 0.05874, -0.05874]),
        (9, [0.33114, 0.26656, 0.11847, -0.00987, -0.04072]),
        (13, [0.24006, 0.21434, 0.14736, 0.06549, 0.00000, -0.02786, -0.01935]),
        (23, [0.14406, 0.13832, 0.12195, 0.0974, 0.0683, 0.03893, 0.01343, -0.00495, -0.01453, -0.01569,
              -0.01092, -0.00428]),
    ],
)
def test_henderson_half_weights_match_the_classic_tables(length, half):
    w = x11.henderson_weights(length)
    mid = length // 2
    np.testing.assert_allclose(w[mid:], half, atol=5.1e-6)
    np.testing.assert_allclose(w, w[::-1], atol=1e-15)
    assert abs(w.sum() - 1.0) < 1e-13


def test_henderson_3_is_the_identity():
    np.testing.assert_allclose(x11.henderson_weights(3), [0.0, 1.0, 0.0], atol=1e-15)


def test_musgrave_h13_ic35_last_point_matches_x11_table():
    u = x11.musgrave_weights(x11.henderson_weights(13), 7, 3.5)
    expected = [-0.09186, -0.05811, 0.01202, 0.11977, 0.24390, 0.35315, 0.42113]
    np.testing.assert_allclose(u, expected, atol=5.1e-6)
    assert abs(u.sum() - 1.0) < 1e-13


def test_musgrave_weights_reproduce_a_straight_line_when_ic_is_tiny():
    # Tic = 0.001 makes R huge: the end filter becomes a local linear extrapolation (spec section 5.3).
    u = x11.musgrave_weights(x11.henderson_weights(5), 3, 0.001)
    line = 2.0 + 0.5 * np.arange(3)
    assert abs(u @ line - line[-1]) < 1e-6  # exact only as R -> infinity; R = 1.27e6 here


def test_centred_ma_weights():
    w12 = x11.centred_ma_weights(12)
    assert w12.size == 13 and w12[0] == w12[-1] == 1 / 24 and np.all(w12[1:-1] == 1 / 12)
    np.testing.assert_array_equal(x11.centred_ma_weights(4), [1 / 8, 1 / 4, 1 / 4, 1 / 4, 1 / 8])
    np.testing.assert_array_equal(x11.centred_ma_weights(7), np.full(7, 1 / 7))


def test_seasonal_column_filters_by_hand():
    m = x11.seasonal_column_matrix(5, "s3x3")
    expected = np.array(
        [
            [11, 11, 5, 0, 0, 0, 0],
            [0.7, 1, 0.7, 0.3, 0, 0, 0],
            [1, 2, 3, 2, 1, 0, 0],
            [0, 0.3, 0.7, 1, 0.7, 0, 0],
            [0, 0, 5, 11, 11, 0, 0],
        ]
    )[:, :5] / np.array([27, 2.7, 9, 2.7, 27])[:, None]
    np.testing.assert_allclose(m, expected, atol=1e-15)
    m = x11.seasonal_column_matrix(7, "s3x5")
    np.testing.assert_allclose(m[0], np.array([17, 17, 17, 9, 0, 0, 0]) / 60, atol=1e-15)
    np.testing.assert_allclose(m[1], np.array([15, 15, 15, 11, 4, 0, 0]) / 60, atol=1e-15)
    np.testing.assert_allclose(m[2], np.array([9, 13, 13, 13, 8, 4, 0]) / 60, atol=1e-15)
    np.testing.assert_allclose(m[3], np.array([1, 2, 3, 3, 3, 2, 1]) / 15, atol=1e-15)
    np.testing.assert_allclose(m[6], m[0][::-1], atol=1e-15)
    np.testing.assert_allclose(x11.seasonal_column_matrix(5, "s3x5")[2], np.full(5, 0.2), atol=1e-15)
    np.testing.assert_allclose(x11.seasonal_column_matrix(4, "s3x1")[0], [0.61, 0.39, 0, 0], atol=1e-15)
    m = x11.seasonal_column_matrix(12, "s3x9")
    np.testing.assert_allclose(m[0, :6], [0.246, 0.221, 0.197, 0.173, 0.112, 0.051], atol=1e-15)
    np.testing.assert_allclose(m[5], np.r_[[1, 2, 3, 3, 3, 3, 3, 3, 3, 2, 1], 0] / 27, atol=1e-15)
    # A 7-value column: 3x9 rows 3-5 need 8+ values, so they are the column mean.
    np.testing.assert_allclose(x11.seasonal_column_matrix(7, "s3x9")[3], np.full(7, 1 / 7), atol=1e-15)
    # 3x15 needs 20 values per column, else stable.
    np.testing.assert_allclose(x11.seasonal_column_matrix(19, "s3x15"), np.full((19, 19), 1 / 19), atol=1e-15)
    m = x11.seasonal_column_matrix(25, "s3x15")
    np.testing.assert_allclose(m[12, 4:21], np.r_[1, 2, [3] * 13, 2, 1] / 45, atol=1e-15)
    for name in ("s3x1", "s3x3", "s3x5", "s3x9", "s3x15", "stable"):
        for k in (5, 6, 8, 11, 20, 23):
            np.testing.assert_allclose(x11.seasonal_column_matrix(k, name).sum(axis=1), 1.0, atol=1e-12)


def test_weights_equal_the_dense_oracle_s_own_formulation():
    # tests/x11_dense.py derives Henderson weights from their least-squares definition and the
    # Musgrave ends from the least-squares problem the spec's closed form solves, both exactly.
    import x11_dense

    for length in range(3, 33, 2):
        np.testing.assert_allclose(x11.henderson_weights(length), x11_dense.henderson_weights(length),
                                   rtol=0, atol=1e-16, err_msg=f"H{length}")
    for length in (5, 7, 9, 13, 23):
        for ic in (0.001, 1.0, 3.5, 4.5):
            for m in range((length + 1) // 2, length):
                got = x11.musgrave_weights(x11.henderson_weights(length), m, ic)
                np.testing.assert_allclose(got, x11_dense.musgrave_weights(length, m, ic), rtol=0, atol=1e-15,
                                           err_msg=f"H{length} M={m} IC={ic}")
    for name in ("s3x1", "s3x3", "s3x5", "s3x9", "s3x15", "stable"):
        for k in range(5, 61):
            np.testing.assert_allclose(x11.seasonal_column_matrix(k, name), x11_dense.column_filter(k, name),
                                       rtol=0, atol=1e-15, err_msg=f"{name} k={k}")


# ------------------------------------------------------------------------------------------------
# Nonlinear steps on small arrays (spec sections 6.2, 6.3, 7)
# ------------------------------------------------------------------------------------------------
def test_extreme_weights_two_passes_by_hand():
    irr = jnp.asarray([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 2.0, 10.0, 0.0])
    window = np.array([0, 0, 0, 0, 0, 0, 0, 0, -1])  # the last sample is outside the range
    years = np.arange(9)[None]  # one "year" of 9 samples; its sigma range is the 8 inside the range
    w = np.asarray(jax.jit(x11.extreme_weights)(irr, window, years, np.array([[0]]), 1.5, 2.5))
    # Pass 1: sigma = sqrt(110/8); 10 is beyond 2.5 sigma. Pass 2: sigma = sqrt(10/7) without it.
    s2 = np.sqrt(10.0 / 7.0)
    np.testing.assert_allclose(w, [1, 1, 1, 1, 1, 1, 2.5 - 2.0 / s2, 0.0, 1.0], atol=1e-6)


def test_extreme_weights_zero_sigma_window_keeps_weights():
    irr = jnp.asarray([0.0, 0.0, 0.0, 0.0, 3.0, -3.0, 3.0, -3.0])
    window = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    years = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    sigma_years = np.array([[0, 2], [1, 2]])  # year 2 = none: pads a window's years
    w = jax.jit(x11.extreme_weights)(irr, window, years, sigma_years, 1.5, 2.5)
    np.testing.assert_array_equal(np.asarray(w), np.ones(8))


def test_replace_extremes_by_hand():
    x = np.arange(1.0, 10.0) ** 2  # 1 4 9 ... 81
    xs = jnp.asarray(np.r_[x, x + 100.0])
    # Column 0 = samples 0..8, column 1 = samples 9..17.
    columns = np.array([np.arange(9), np.arange(9, 18)], dtype=np.int32)
    counts = np.array([9, 9], dtype=np.int32)
    w = np.ones(18)
    w[[0, 4, 8]] = [0.0, 0.5, 0.2]
    w[[10, 11]] = [0.0, 0.5]
    out = np.asarray(jax.jit(lambda a, b: x11.replace_extremes(a, b, columns, counts))(xs, jnp.asarray(w)))
    exp = np.r_[x, x + 100.0]
    exp[0] = (4 + 9 + 16 + 36) / 4  # first two: the first 4 full values of the column
    exp[4] = (0.5 * 25 + 9 + 16 + 36 + 49) / 4.5  # central: 2 nearest full on each side
    exp[8] = (0.2 * 81 + 16 + 36 + 49 + 64) / 4.2  # last two: the last 4 full values
    y = x + 100.0
    exp[10] = (y[0] + y[3] + y[4] + y[5]) / 4
    exp[11] = (0.5 * y[2] + y[0] + y[3] + y[4] + y[5]) / 4.5  # 1 full before -> 3 after
    np.testing.assert_allclose(out, exp, rtol=1e-6)


def test_replace_extremes_falls_back_to_the_column_mean():
    xs = jnp.asarray([1.0, 4.0, 9.0, 16.0])
    columns, counts = np.array([[0, 1, 2, 3]]), np.array([4])
    replace = jax.jit(lambda a, b: x11.replace_extremes(a, b, columns, counts))
    out = np.asarray(replace(xs, jnp.asarray([0.0, 1.0, 1.0, 0.3])))
    np.testing.assert_allclose(out, [7.5, 4.0, 9.0, 7.5], rtol=1e-6)


@pytest.mark.parametrize("n, start", [(96, 1), (131, 4)])
def test_moving_seasonality_ratio_matches_a_direct_loop(n, start):
    with jax.enable_x64(True):
        y, _, _ = _series(n, 12, 3, noise=0.5)
        cfg = x11._resolve_config(n, 12, "msr", 13, (1.5, 2.5), start, None, False)
        got = np.asarray(jax.jit(x11.moving_seasonality_ratio)(jnp.asarray(y), *x11._msr_layout(cfg)))
    # Truncation k spans [0, e_k]: e_0 is the last sample that ends a calendar year, e_k = e_0 - 12 k,
    # as long as the span holds 5 years (down to columns of 5 values).
    e0 = max(t for t in range(n) if (t + start) % 12 == 0)
    spans = [e for e in range(e0, -1, -12) if e + 1 >= 60]
    assert len(spans) >= 4 and got.shape[0] >= len(spans)
    for k, e in enumerate(spans):
        a = b = 0.0
        for j in range(12):
            v = y[np.arange(j, e + 1, 12)]
            ext = np.r_[[v[:3].mean()] * 3, v, [v[-3:].mean()] * 3]
            s7 = np.convolve(ext, np.ones(7) / 7, "valid")
            big_n = v.size - 1
            if big_n >= 6:
                cs = 1.732051 * big_n / (8.485281 + 1.732051 * (big_n - 6))
                fis = 12.247449 * big_n / (73.239334 + 12.247449 * (big_n - 6))
            else:
                fis, cs = {4: (1.01779, 1.55291), 5: (1.01383, 1.30095)}[big_n]
            a += fis * np.abs(np.diff(v - s7)).sum()
            b += cs * np.abs(np.diff(s7)).sum()
        assert abs(got[k] - a / b) < 1e-12 * a / b
    np.testing.assert_array_equal(got[len(spans) :], 999.99)  # padding for other starts


# ------------------------------------------------------------------------------------------------
# Whole decomposition: properties at any period, vmap, jit, float32
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("period", [7, 17, 24])
def test_known_seasonal_is_recovered_at_other_periods(period):
    y, seasonal, trend = _series(12 * period, period, period, noise=0.1, outliers=2)
    with jax.enable_x64(True):
        r = x11.decompose(y, period, seasonal_ma="s3x5", trend_ma=period if period % 2 else period + 1)
        d10, d11, d12, d13 = (np.asarray(a) for a in (r.seasonal, r.adjusted, r.trend, r.irregular))
        t = {k: np.asarray(v) for k, v in r.tables.items()}
    assert d10.dtype == np.float64 and d10.shape == y.shape
    # Additive identities hold exactly.
    np.testing.assert_array_equal(d11, y - d10)
    np.testing.assert_array_equal(d13, d11 - d12)
    np.testing.assert_array_equal(t["d1"], y - t["c20"])
    np.testing.assert_array_equal(t["c1"], y - t["b20"])
    # Year-ahead seasonal values (spec section 3.5).
    last, prev = d10[-period:], d10[-2 * period : -period]
    np.testing.assert_allclose(np.asarray(r.seasonal_ahead), last + 0.5 * (last - prev), rtol=1e-14)
    # The known seasonal and trend come back to the noise level (sigma 0.1), outliers included.
    err = d10 - seasonal
    assert np.sqrt(np.mean(err**2)) < 0.1, np.sqrt(np.mean(err**2))
    assert np.abs(err).max() < 0.3
    assert np.sqrt(np.mean((d12 - trend) ** 2)) < 0.15
    # The two 15-sigma outliers are flagged (weight 0) by C17 and kept out of D12.
    idx = (np.arange(1, 3) * y.size) // 3
    np.testing.assert_array_equal(t["c17"][idx], 0.0)
    # Omega1-only tables are NaN outside [h, n-1-h].
    h = period // 2
    assert np.isnan(t["b2"][:h]).all() and np.isnan(t["b2"][-h:]).all() and np.isfinite(t["b2"][h:-h]).all()


def test_automatic_choices_run_at_an_odd_period():
    y, seasonal, _ = _series(10 * 17, 17, 5, noise=0.1)
    with jax.enable_x64(True):
        r = x11.decompose(y, 17, seasonal_ma="msr", trend_ma=None)
        assert np.asarray(r.trend_lengths).tolist() == [17, 17, 17, 17]  # N0 = P for odd P
        assert int(r.msr_filter) in (3, 5, 9)
        assert np.sqrt(np.mean((np.asarray(r.seasonal) - seasonal) ** 2)) < 0.1


def test_vmap_and_batch_axes_equal_a_python_loop_and_jit_works():
    # Automatic trend and MSR: the data-dependent choices differ between the series of the batch.
    ys = np.stack([_series(72, 12, s, noise=0.3 + 1.5 * s, outliers=2)[0] for s in range(6)]).reshape(2, 3, 72)
    kw = dict(seasonal_ma="msr", trend_ma=None, start=3)
    names = ("seasonal", "adjusted", "trend", "irregular", "trend_lengths", "msr_filter")
    with jax.enable_x64(True):
        batched = x11.decompose(ys, 12, **kw)
        vmapped = jax.vmap(lambda s: x11.decompose(s, 12, **kw))(jnp.asarray(ys.reshape(6, 72)))
        one = jax.jit(lambda s: x11.decompose(s, 12, **kw))
        loop = [one(jnp.asarray(s)) for s in ys.reshape(6, 72)]
        got = {k: np.asarray(getattr(batched, k)).reshape((6,) + getattr(batched, k).shape[2:]) for k in names}
        via_vmap = {k: np.asarray(getattr(vmapped, k)) for k in names}
        ref = {k: np.stack([np.asarray(getattr(r, k)) for r in loop]) for k in names}
    for k in names:
        np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12, err_msg=k)
        np.testing.assert_allclose(via_vmap[k], ref[k], rtol=0, atol=1e-12, err_msg=k)
    assert len({tuple(r) for r in ref["trend_lengths"]}) > 1, "the batch should mix automatic trend choices"
    assert batched.seasonal.shape == (2, 3, 72) and batched.seasonal_ahead.shape == (2, 3, 12)
    assert batched.trend_lengths.shape == (2, 3, 4) and batched.tables["b17"].shape == (2, 3, 72)


def test_float32_runs_and_stays_close_to_float64():
    y, _, _ = _series(144, 12, 11, noise=1.0, outliers=3)
    r32 = x11.decompose(y.astype(np.float32), 12)
    assert r32.seasonal.dtype == jnp.float32
    with jax.enable_x64(True):
        r64 = x11.decompose(y, 12)
        d64 = {k: np.asarray(getattr(r64, k)) for k in ("seasonal", "adjusted", "trend", "irregular")}
        w64 = np.asarray(r64.tables["c17"])
    scale = np.abs(y).max()
    for k, v in d64.items():
        rel = np.abs(np.asarray(getattr(r32, k), dtype=np.float64) - v).max() / scale
        assert rel < 1e-5, (k, rel)
    # The extreme-value decisions (zero / partial / full weight) are the same here.
    w32 = np.asarray(r32.tables["c17"])
    np.testing.assert_array_equal(w32 == 0, w64 == 0)
    np.testing.assert_array_equal(w32 == 1, w64 == 1)


def test_trend_and_seasonal_of_a_pure_seasonal_plus_line():
    # No noise: the seasonal is exactly periodic and the trend a line, which the symmetric Henderson
    # keeps and Musgrave ends with a tiny I/C (R = 4 / (pi 0.001^2)) keep to about 1/R;
    # with stable seasonals D10 is then the (zero-mean) seasonal pattern itself.
    n, p = 144, 12
    t = np.arange(n, dtype=np.float64)
    pattern = np.array([3.0, -1.0, -4.0, 2.0, 0.5, 1.5, -2.0, -0.5, 1.0, 0.0, -1.5, 1.0])
    y = 10.0 + 0.25 * t + pattern[t.astype(int) % p]
    with jax.enable_x64(True):
        r = x11.decompose(y, p, seasonal_ma="stable", trend_ma=13, trend_ic=0.001)
        np.testing.assert_allclose(np.asarray(r.seasonal), pattern[t.astype(int) % p], atol=1e-6)
        np.testing.assert_allclose(np.asarray(r.trend), 10.0 + 0.25 * t, atol=1e-6)
        np.testing.assert_allclose(np.asarray(r.irregular), 0.0, atol=1e-6)


def test_msr_is_skipped_when_period_one_is_s3x1():
    # X-13 (getx11.f) runs the global MSR only if period 1's filter is not s3x1; the oracle test
    # "syn-msr-after-s3x1" checks the resulting tables against the binary.
    def active(filters):
        return x11._resolve_config(120, 4, filters, 5, (1.5, 2.5), 1, None, False).has_msr

    assert active("msr") and active(("s3x3", "msr", "msr", "msr")) and active(("msr", "s3x1", "s3x1", "s3x1"))
    assert not active(("s3x1", "msr", "msr", "msr")) and not active("s3x5")


# ------------------------------------------------------------------------------------------------
# Input errors
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(period=1), "period must be an integer >= 2"),
        (dict(period=2.5), "period must be an integer >= 2"),
        (dict(period=12, n=35), "at least 3 full periods"),
        (dict(trend_ma=12), "trend_ma must be an odd integer"),
        (dict(trend_ma=1), "trend_ma must be an odd integer"),
        (dict(seasonal_ma="s3x7"), "unknown filter 's3x7'"),
        (dict(seasonal_ma=("s3x3",) * 5), "sequence of period = 12 names"),
        (dict(start=13), "start must be an integer calendar position 1..period"),
        (dict(sigma_limits=(2.5, 1.5)), "0 < lo <= hi"),
        (dict(trend_ma=None, trend_ic=3.5), "trend_ic needs a fixed trend_ma"),
        (dict(bad=np.nan), "y must be finite"),
        (dict(bad=np.inf), "y must be finite"),
    ],
)
def test_bad_input_raises_a_clear_value_error(kwargs, match):
    kwargs = dict(kwargs)
    period = kwargs.pop("period", 12)
    n = kwargs.pop("n", 48)
    y = np.linspace(1.0, 2.0, n)
    if "bad" in kwargs:
        y[5] = kwargs.pop("bad")
    with pytest.raises(ValueError, match=match):
        x11.decompose(y, period, **kwargs)


# ------------------------------------------------------------------------------------------------
# Linear cost in n (long clips): no n x n operator, banded operators equal the dense ones
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("options", [dict(seasonal_ma="s3x5", trend_ma=13), dict(seasonal_ma="msr", trend_ma=None)])
def test_operator_sizes_grow_linearly_with_n(options):
    def nbytes(n):
        cfg = x11._resolve_config(n, 12, options["seasonal_ma"], options["trend_ma"], (1.5, 2.5), 1, None, False)
        return sum(np.asarray(v).nbytes for v in x11._operators(cfg).values())

    small, large = nbytes(600), nbytes(1200)
    assert large < 2.2 * small, f"operators of n = 1200 take {large / small:.2f}x the bytes of n = 600"


def _as_matrix(apply, n: int) -> np.ndarray:
    """The n x n matrix of a linear map of (n,) series, column by column (vmapped over the identity)."""
    return np.asarray(jax.vmap(apply)(jnp.eye(n))).T


@pytest.mark.parametrize(
    "n, period, seasonal, start",
    [
        (720, 12, "s3x5", 1),  # 60-year columns: end blocks read at the reference length
        (300, 12, "s3x15", 7),
        (144, 12, ("s3x3", "s3x5", "s3x9", "stable", "s3x1", "x11default", "s3x3", "s3x5", "s3x9", "stable",
                   "s3x15", "msr"), 1),
        (90, 12, "s3x9", 4),  # 7-8 values per column: s3x9's rows fall back to the column mean
        (50, 12, "s3x5", 1),  # under 5 years: stable
        (69, 4, ("s3x1", "s3x3", "stable", "s3x9"), 3),
        (119, 17, "s3x5", 5),
    ],
)
def test_banded_seasonal_filters_equal_the_dense_matrices(n, period, seasonal, start):
    import x11_dense

    with jax.enable_x64(True):
        cfg = x11._resolve_config(n, period, seasonal, 13 if n >= 13 else 3, (1.5, 2.5), start, None, False)
        ops = x11._device_operators(cfg, "float64")
        h = cfg.h
        cases = [("sf1", "sf1_src", h, n - 1 - h, 1, None), ("sf2", "sf2_src", 0, n - 1, 2, None)]
        if cfg.has_msr:
            cases += [("msr", "sf2_src", 0, n - 1, 2, (i, c)) for i, c in enumerate(("s3x3", "s3x5", "s3x9"))]
        for prefix, src, lo, hi, stage, choice in cases:
            cols = x11._columns(ops, prefix)
            if choice is not None:
                cols = {k: v[choice[0]] for k, v in cols.items()}
            got = _as_matrix(lambda x: x11._seasfilt(x, ops, cols, ops[src], lo, hi, period), n)
            want = x11_dense.seasfilt_matrix(n, period, seasonal, lo, hi, stage, start=start,
                                             msr_choice=None if choice is None else choice[1])
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-14, err_msg=f"{prefix} {choice}")
        np.testing.assert_array_equal(np.eye(n)[ops["extend_src"]], x11_dense.extend_matrix(n, period))
        got = _as_matrix(lambda x: x11._centred(x, ops["ma"]), n)
        np.testing.assert_allclose(got, x11_dense.ma_matrix(n, period), rtol=0, atol=1e-15)


@pytest.mark.parametrize("n, period", [(12, 4), (25, 4), (36, 12), (61, 12), (200, 12)])
def test_banded_henderson_trends_equal_the_dense_matrices(n, period):
    import x11_dense

    with jax.enable_x64(True):
        for trend_ma, tic, true7term in [(3, 1.0, False), (5, 0.001, False), (7, 1.0, False), (7, 4.5, True),
                                         (9, 1.0, False), (13, 3.5, False), (13, 4.5, False), (23, 4.5, False)]:
            if trend_ma > n:
                continue
            cfg = x11._resolve_config(n, period, "s3x5", trend_ma, (1.5, 2.5), 1, tic, true7term)
            ops = x11._device_operators(cfg, "float64")
            got = _as_matrix(lambda x: x11._banded(x, ops["trend_kernel"], ops["trend_head"], ops["trend_tail"])[0], n)
            want = x11_dense.henderson_matrix(n, trend_ma, tic, true7term)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15, err_msg=f"H{trend_ma} {tic} {true7term}")
        if period != 12:
            return
        # The automatic rule's candidates (N0 = 13 with four Tic states, H9, H23).
        cfg = x11._resolve_config(n, 12, "s3x5", None, (1.5, 2.5), 1, None, False)
        ops = x11._device_operators(cfg, "float64")
        for c, (length, tic) in enumerate([(13, 3.5), (13, 1.0), (13, 4.5), (13, 0.001), (9, 1.0), (23, 4.5)]):
            got = _as_matrix(lambda x: x11._banded(x, ops["trend_kernel"], ops["trend_head"], ops["trend_tail"])[c], n)
            np.testing.assert_allclose(got, x11_dense.henderson_matrix(n, length, tic, False), rtol=0, atol=1e-15)


def _replace_loop(x: np.ndarray, w: np.ndarray, columns: list[np.ndarray]) -> np.ndarray:
    """Spec section 6.3 written as a loop over each column's values (an independent reference)."""
    out = x.copy()
    for col in columns:
        v, wt = x[col], w[col]
        k = v.size
        full = np.flatnonzero(wt >= 1)
        for i in np.flatnonzero(wt < 1):
            if i <= 1:
                pick = full[:4]
            elif i >= k - 2:
                pick = full[-4:]
            else:
                before, after = full[full < i], full[full > i]
                nb = min(before.size, max(2, 4 - after.size))
                pick = np.r_[before[before.size - nb :], after[: 4 - nb]]
            out[col[i]] = (wt[i] * v[i] + v[pick].sum()) / (4 + wt[i]) if pick.size == 4 else v.mean()
    return out


def test_replace_extremes_equals_a_loop_with_many_extremes():
    rng = np.random.default_rng(5)
    n, p = 240, 12
    x = rng.normal(size=n)
    w = np.where(rng.random(n) < 0.35, rng.choice([0.0, 0.3, 0.9], n), 1.0)  # runs of extremes in a column too
    w[np.arange(3, n, p)[:9]] = 0.0  # a column with no full value among its first nine
    idx, counts = np.stack([np.arange(j, n, p) for j in range(p)]), np.full(p, n // p)
    with jax.enable_x64(True):
        got = np.asarray(x11.replace_extremes(jnp.asarray(x), jnp.asarray(w), idx, counts))
    want = _replace_loop(x, w, [np.arange(j, n, p) for j in range(p)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_a_long_series_equals_its_pieces_away_from_their_ends():
    # 19,992 samples (1,666 years of 12). With fixed filters every step is local (column filters,
    # Henderson, 5-year sigma windows, replacement by neighbours: influence reaches about 370
    # samples here), so 480 samples or more from a piece's cut ends, a calendar-aligned piece gives
    # the same tables as the whole series; the pieces' own ends are X-11's end treatment (checked
    # against X-13 by the oracle tests) and the whole series' ends are the first and last piece's.
    n, m, margin = 19_992, 1_200, 480
    y, seasonal, _ = _series(n, 12, 21, noise=0.5, outliers=40)
    opts = dict(seasonal_ma="s3x5", trend_ma=13)
    starts = (0, 9_600, n - m)  # multiples of 12: every piece starts in period 1
    with jax.enable_x64(True):
        whole = {k: np.asarray(v) for k, v in x11.decompose(y, 12, **opts).tables.items()}
        pieces = x11.decompose(np.stack([y[a : a + m] for a in starts]), 12, **opts)
        pieces = {k: np.asarray(v) for k, v in pieces.tables.items()}
    for i, a in enumerate(starts):
        lo = 0 if a == 0 else margin
        hi = m if a + m == n else m - margin
        for k in ("b10", "b17", "c17", "d10", "d11", "d12", "d13"):
            np.testing.assert_allclose(pieces[k][i, lo:hi], whole[k][a + lo : a + hi], rtol=0, atol=1e-9, err_msg=k)
    assert np.sqrt(np.mean((whole["d10"] - seasonal) ** 2)) < 0.3
