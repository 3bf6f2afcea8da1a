"""Additive X-11 seasonal adjustment (X-13ARIMA-SEATS ``x11`` spec) in pure JAX, for any period P >= 2.

This follows the rules written out in docs/x11.md ("The rules, section by section"; the section
numbers below and in the docstrings, "spec section 3.1", refer to its sections): the B, C and D
tables of X-13's additive X-11 with extreme-value weights and SI replacement, the seasonal filters
s3x1 s3x3 s3x5 s3x9 s3x15 stable x11default msr, Henderson trends of any odd length with Musgrave
end weights (the 7-term rule, the Tic class values and their persistence), the automatic Henderson
choice (``trend_ma=None``) and the automatic seasonal filter (``seasonal_ma="msr"``).

Layout. Everything linear depends only on the static configuration (n, P, start, filters, Tic), so
it is built once per configuration in float64 numpy (cached) and cast to the dtype of the series.
No operator is an n x n matrix: each moving average is one interior kernel (a convolution) plus a
fixed number of end rows at each end, and the seasonal filters run per column (stride P), so
memory and time grow linearly with n. The nonlinear parts (extreme weights, replacement, MSR choice, automatic
Henderson choice, Tic persistence) are written with masks and ``jnp.where`` on static index
layouts, so :func:`decompose` jits and vmaps over any leading batch axes.

Generalisation to any P (spec section 11): P odd centres with the simple P-term MA and starts the
automatic Henderson choice at N0 = P (P + 1 for even P); everything else ("years" of P samples,
5-year windows, the MSR thresholds, the I/C rescaling 12 / P, the 9/23/7 choices) is kept as X-13
has it for P = 4 and 12.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "FILTER_NAMES",
    "TABLE_NAMES",
    "X11Config",
    "X11Result",
    "decompose",
    "henderson_weights",
    "musgrave_weights",
    "centred_ma_weights",
    "seasonal_column_matrix",
    "extreme_weights",
    "replace_extremes",
    "moving_seasonality_ratio",
]

#: Seasonal filter names accepted by ``seasonal_ma`` (spec section 3).
FILTER_NAMES = ("s3x1", "s3x3", "s3x5", "s3x9", "s3x15", "stable", "x11default", "msr")
#: Tables returned in :attr:`X11Result.tables` (spec section 8; b4, b9, c9 are the ones X-13 cannot save).
TABLE_NAMES = (
    "b1 b2 b3 b4 b5 b6 b7 b8 b9 b10 b11 b13 b17 b20 "
    "c1 c2 c4 c5 c6 c7 c9 c10 c11 c13 c17 c20 "
    "d1 d2 d4 d5 d6 d7 d8 d9 d10 d11 d12 d13"
).split()
#: Tables defined only on the span left by a centred P-term MA, [h, n-1-h] (NaN outside).
_OMEGA1_TABLES = ("b2", "b3", "b4", "c2", "c4", "d2", "d4")

_MSR_FILTERS = ("s3x3", "s3x5", "s3x9")  # D10 candidates of the MSR rule, codes 0, 1, 2
_PI = 3.14159265358979  # the value X-13 uses in the Musgrave R (spec section 4.2)
_HI = jax.lax.Precision.HIGHEST  # no TF32 / bf16 passes on GPUs: float32 must mean float32

# s3x9 / s3x15 end rows (spec section 3.1); row jj uses the first jj + half values.
_S3X9_ENDS = (
    (0.246, 0.221, 0.197, 0.173, 0.112, 0.051),
    (0.208, 0.192, 0.176, 0.160, 0.144, 0.092, 0.028),
    (0.173, 0.163, 0.154, 0.143, 0.133, 0.123, 0.079, 0.032),
    (0.141, 0.137, 0.132, 0.128, 0.123, 0.117, 0.113, 0.075, 0.034),
    (0.084, 0.120, 0.118, 0.117, 0.116, 0.114, 0.113, 0.111, 0.073, 0.034),
)
_S3X15_A = (0.16, 0.14667, 0.13333, 0.12, 0.10667, 0.09333, 0.08)
_S3X15_LAST = (0.02222, 0.02220, 0.02223, 0.02221, 0.02219, 0.02222, 0.02220)
_S3X15_ENDS = tuple(
    (a,) * 5 + (0.06667,) * (jj + 1) + (0.04444, last)
    for jj, (a, last) in enumerate(zip(_S3X15_A, _S3X15_LAST), start=1)
) + ((0.04889,) + (0.07111,) * 4 + (0.06667,) * 9 + (0.04444, 0.02220),)

# MSR correction factors (fis, cs) for N = 2..5 values of a column minus one (spec section 7).
_MSR_SMALL = {2: (1.0, 1.0), 3: (1.02584, 3.0), 4: (1.01779, 1.55291), 5: (1.01383, 1.30095)}


# ------------------------------------------------------------------------------------------------
# Filter weights (float64 numpy; pure)
# ------------------------------------------------------------------------------------------------
def henderson_weights(length: int) -> np.ndarray:
    """Symmetric Henderson weights w_{-(N-1)/2..(N-1)/2} of odd length N >= 3 (spec eq. in section 4.1)."""
    if length < 3 or length % 2 == 0:
        raise ValueError(f"henderson_weights: length must be an odd integer >= 3, got {length!r}")
    m = (length + 3) // 2
    j = np.arange(-(length - 1) // 2, (length - 1) // 2 + 1, dtype=np.float64)
    num = ((m - 1) ** 2 - j**2) * (m**2 - j**2) * ((m + 1) ** 2 - j**2) * (3 * m**2 - 16 - 11 * j**2)
    den = 8 * m * (m**2 - 1) * (4 * m**2 - 1) * (4 * m**2 - 9) * (4 * m**2 - 25)
    return 315.0 * num / den


def musgrave_weights(symmetric: np.ndarray, available: int, ic: float) -> np.ndarray:
    """Musgrave asymmetric end weights u_1..u_M (spec eq. in section 4.2).

    ``symmetric`` is the full filter c_1..c_K (K odd), ``available`` is M, the number of
    observations on hand, (K+1)/2 <= M <= K-1, indexed oldest to newest with the target point at
    index (K+1)/2; ``ic`` is the class value Tic (R = 4 / (pi * ic^2)).
    """
    c = np.asarray(symmetric, dtype=np.float64)
    k = c.size
    m = int(available)
    if k % 2 == 0 or not (k + 1) // 2 <= m <= k - 1:
        raise ValueError(f"musgrave_weights: need odd K and (K+1)/2 <= M <= K-1, got K={k}, M={m}")
    if not ic > 0:
        raise ValueError(f"musgrave_weights: ic must be > 0, got {ic!r}")
    j = np.arange(m + 1, k + 1, dtype=np.float64)
    d1 = c[m:].sum()
    d2 = ((j - (m + 1) / 2.0) * c[m:]).sum()
    r = 4.0 / (_PI * ic * ic)
    i = np.arange(1, m + 1, dtype=np.float64)
    return c[:m] + d1 / m + d2 * r * (i - (m + 1) / 2.0) / (1.0 + r * m * (m - 1) * (m + 1) / 12.0)


def centred_ma_weights(period: int) -> np.ndarray:
    """Weights of the centred MA M_P (spec section 2): 2xP for even P (P+1 terms), simple P-term for odd P."""
    if period % 2 == 0:
        w = np.full(period + 1, 1.0 / period)
        w[0] = w[-1] = 1.0 / (2 * period)
        return w
    return np.full(period, 1.0 / period)


def _mxn_weights(m: int, n: int) -> np.ndarray:
    return np.convolve(np.ones(m), np.ones(n)) / (m * n)


def _rows_with_ends(k: int, central: np.ndarray, ends: Sequence[Sequence[float]]) -> np.ndarray:
    """k x k matrix: ``central`` in the middle rows, end rows jj use the first jj+half values (renormalised)."""
    half = central.size // 2
    w = np.zeros((k, k))
    for i in range(half, k - half):
        w[i, i - half : i + half + 1] = central
    for jj, row in enumerate(ends, start=1):
        r, mr = jj - 1, k - jj
        if r > mr:
            break
        if jj + half > k:
            w[r, :] = 1.0 / k
            w[mr, :] = 1.0 / k
        else:
            row = np.asarray(row) / np.sum(row)
            w[r, : jj + half] = row
            w[mr, k - jj - half :] = row[::-1]
    return w


def seasonal_column_matrix(k: int, name: str) -> np.ndarray:
    """k x k matrix of one column's seasonal filter (spec section 3.1): row i gives S_i from s_1..s_k.

    ``name`` is one of s3x1, s3x3, s3x5, s3x9, s3x15, stable (stage names already resolved).
    """
    if k < 1:
        raise ValueError(f"seasonal_column_matrix: a column needs at least 1 value, got k={k}")
    stable = np.full((k, k), 1.0 / k)
    if name == "stable":
        return stable
    w = np.zeros((k, k))
    if name == "s3x1":
        if k < 2:
            return stable
        for i in range(1, k - 1):
            w[i, i - 1 : i + 2] = 1.0 / 3.0
        w[0, :2] = (0.61, 0.39)
        w[-1, -2:] = (0.39, 0.61)
        return w
    if name == "s3x3":
        if k < 3:
            return stable
        for i in range(2, k - 2):
            w[i, i - 2 : i + 3] = _mxn_weights(3, 3)
        w[0, :3] = np.array([11.0, 11.0, 5.0]) / 27.0
        w[-1, -3:] = np.array([5.0, 11.0, 11.0]) / 27.0
        if k == 3:
            w[1, :] = 1.0 / 3.0
        else:
            w[1, :4] = np.array([0.7, 1.0, 0.7, 0.3]) / 2.7
            w[-2, -4:] = np.array([0.3, 0.7, 1.0, 0.7]) / 2.7
        return w
    if name == "s3x5":
        if k < 4:
            return stable
        for i in range(3, k - 3):
            w[i, i - 3 : i + 4] = _mxn_weights(3, 5)
        w[0, :4] = np.array([17.0, 17.0, 17.0, 9.0]) / 60.0
        w[-1, -4:] = w[0, :4][::-1]
        if k == 4:
            w[1, :] = w[2, :] = 0.25
            return w
        w[1, :5] = np.array([15.0, 15.0, 15.0, 11.0, 4.0]) / 60.0
        w[-2, -5:] = w[1, :5][::-1]
        if k == 5:
            w[2, :] = 0.2
        else:
            w[2, :6] = np.array([9.0, 13.0, 13.0, 13.0, 8.0, 4.0]) / 60.0
            w[-3, -6:] = w[2, :6][::-1]
        return w
    if name == "s3x9":
        return _rows_with_ends(k, _mxn_weights(3, 9), _S3X9_ENDS)
    if name == "s3x15":
        if k < 20:
            return stable
        return _rows_with_ends(k, _mxn_weights(3, 15), _S3X15_ENDS)
    raise ValueError(f"seasonal_column_matrix: unknown filter {name!r}; expected one of {FILTER_NAMES[:6]}")


# ------------------------------------------------------------------------------------------------
# Static configuration and the linear operators built from it
# ------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class X11Config:
    """Static (hashable) X-11 configuration; everything here is Python-level, not traced."""

    n: int
    """Number of samples."""
    period: int
    """P, samples per "year" (cycle)."""
    start: int
    """Calendar position (1..P) of the first sample."""
    seasonal: tuple[str, ...]
    """One requested filter name per period 1..P (after the s3x15 < 20 years rule)."""
    trend_ma: int | None
    """Henderson length, or None for the automatic choice."""
    tic: float
    """Initial Tic (the Musgrave I/C class value, spec section 5.3)."""
    sigma_limits: tuple[float, float]
    """(lo, hi) extreme-value limits."""
    true7term: bool
    """False: a 7-term Henderson uses 5-term end filters (spec section 5.2)."""

    @property
    def h(self) -> int:
        return self.period // 2

    @property
    def n0(self) -> int:
        """First Henderson length of the automatic rule: P+1 (even P) or P (odd P)."""
        return self.period + 1 if self.period % 2 == 0 else self.period

    @property
    def has_msr(self) -> bool:
        """Whether D10 uses the MSR choice for its msr-coded periods.

        X-13 (getx11.f / sfmsr.f) runs the global MSR selection only when some period is msr and
        period 1's filter code is below msr's in its table, i.e. period 1 is not s3x1; otherwise msr
        periods behave like x11default (3x3, then 3x5) in every stage, D10 included.
        """
        return "msr" in self.seasonal and self.seasonal[0] != "s3x1"


def _period_of(cfg: X11Config, t: np.ndarray | int) -> np.ndarray:
    """0-based calendar period of sample t."""
    return (np.asarray(t) + cfg.start - 1) % cfg.period


def _stage_filter(name: str, stage: int, msr_choice: str | None = None) -> str:
    if name in ("x11default", "msr"):
        if stage == 1:
            return "s3x3"
        if name == "msr" and msr_choice is not None:
            return msr_choice
        return "s3x5"
    return name


# Banded operators: every linear step is one interior kernel plus a fixed number of end rows, so
# its storage and cost grow linearly with n (a moving average is never an n x n matrix).
#: End rows of a seasonal column filter (s3x15 has 8), and how many values at that end they read.
_COL_ENDS = 8
_COL_SPAN = 2 * _COL_ENDS
#: Column length from which every filter's end rows no longer depend on the length.
_COL_REF = 48


@functools.lru_cache(maxsize=256)
def _column_blocks(k: int, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """One column filter of spec section 3.1 for a column of k values as (kernel, head, tail, stable).

    Row i < 8 of the k x k filter is ``head[i] @ s[:16]``, row i >= max(8, k - 8) is
    ``tail[i - k + 8] @ s[k-16:]`` (positions before 0 weigh nothing) and the rows between are the
    central ``kernel`` (17 taps, centred, zero-padded); a stable column is the column mean. The
    blocks are read off :func:`seasonal_column_matrix` at min(k, _COL_REF) values.
    """
    kernel = np.zeros(2 * _COL_ENDS + 1)
    head = np.zeros((_COL_ENDS, _COL_SPAN))
    tail = np.zeros((_COL_ENDS, _COL_SPAN))
    if name == "stable" or (name == "s3x15" and k < 20):
        return kernel, head, tail, True
    ref = seasonal_column_matrix(_COL_REF, name)
    mid = _COL_REF // 2
    kernel[:] = ref[mid, mid - _COL_ENDS : mid + _COL_ENDS + 1]
    if k >= _COL_REF:
        return kernel, ref[:_COL_ENDS, :_COL_SPAN].copy(), ref[-_COL_ENDS:, -_COL_SPAN:].copy(), False
    mat = seasonal_column_matrix(k, name)
    r, m = min(_COL_ENDS, k), min(_COL_SPAN, k)
    head[:r, :m] = mat[:r, :m]
    r0, m0 = max(0, k - _COL_ENDS), max(0, k - _COL_SPAN)
    tail[r0 - k + _COL_ENDS :, m0 - k + _COL_SPAN :] = mat[r0:, m0:]
    return kernel, head, tail, False


def _seasfilt_columns(cfg: X11Config, lo: int, hi: int, stage: int, msr_choice: str | None = None):
    """Per-column filter data of SeasFilt(X; [lo, hi]; stage) (spec 3.1, 3.2): kernels (P, 17),
    heads and tails (P, 8, 16), stable flags (P,), column j starting at sample lo + j."""
    p = cfg.period
    names = [_stage_filter(s, stage, msr_choice) for s in cfg.seasonal]
    short = hi - lo + 1 < 5 * p
    blocks = []
    for j in range(lo, lo + p):
        k = (hi - j) // p + 1
        blocks.append(_column_blocks(k, "stable" if short else names[_period_of(cfg, j)]))
    kernel, head, tail, stable = (np.stack(v) for v in zip(*blocks))
    return {"kernel": kernel, "head": head, "tail": tail, "stable": stable}


def _centring_source(cfg: X11Config, lo: int, hi: int) -> np.ndarray:
    """Row of the centred MA each t in [lo, hi] takes its centring value from (spec section 3.3)."""
    n, p, h = cfg.n, cfg.period, cfg.h
    src = np.arange(n, dtype=np.int32)
    stable_fill = [s == "stable" for s in cfg.seasonal]
    for i in range(1, h + 1):
        t = lo + h - i
        src[t] = t + p if stable_fill[_period_of(cfg, t)] else lo + h
        t = hi - h + i
        src[t] = t - p if stable_fill[_period_of(cfg, t)] else hi - h
    return src


def _extend_source(n: int, p: int) -> np.ndarray:
    """Sample each t copies when stage-1 seasonals extend to the full span (spec section 3.4)."""
    h = p // 2
    src = np.arange(n, dtype=np.int32)
    for t in range(n - h, n):
        src[t] = src[t - p]
    for t in range(h - 1, -1, -1):
        src[t] = src[t + p]
    return src


def _henderson_matrix(n: int, length: int, tic: float, true7term: bool) -> np.ndarray:
    """n x n Henderson trend with Musgrave end weights (spec sections 4, 5.1, 5.2).

    Built only at a small n, to read off the end blocks of :func:`_henderson_blocks`.
    """
    mat = np.zeros((n, n))
    if length == 7 and not true7term:
        sym7, sym5 = henderson_weights(7), henderson_weights(5)
        for t in range(3, n - 3):
            mat[t, t - 3 : t + 4] = sym7
        for t in (2, n - 3):
            mat[t, t - 2 : t + 3] = sym5
        ends_from, k, ic = sym5, 5, 0.001
    else:
        sym = henderson_weights(length)
        half = length // 2
        for t in range(half, n - half):
            mat[t, t - half : t + half + 1] = sym
        ends_from, k, ic = sym, length, tic
    for i in range(1, (k - 1) // 2 + 1):
        m = (k + 1) // 2 + i - 1
        u = musgrave_weights(ends_from, m, ic)
        mat[n - i, n - m :] = u
        mat[i - 1, :m] = u[::-1]
    return mat


def _henderson_blocks(length: int, tic: float, true7term: bool, r: int) -> tuple[np.ndarray, ...]:
    """Henderson trend (any n >= 2r + 1) as (kernel (2r+1,), head (r, 2r), tail (r, 2r)), r >= length // 2.

    Rows t < r are ``head[t] @ x[:2r]``, rows t >= n - r are ``tail[t - n + r] @ x[n-2r:]``, the
    rows between the centred kernel (zero-padded to 2r + 1 taps).
    """
    size = 4 * r + 3
    mat = _henderson_matrix(size, length, tic, true7term)
    mid = size // 2
    return mat[mid, mid - r : mid + r + 1], mat[:r, : 2 * r], mat[size - r :, size - 2 * r :]


def _xw_window_list(n: int, p: int, start: int, lo: int, hi: int) -> list[tuple[int, int, int, int]]:
    """Windows (assign lo, assign hi, sigma lo, sigma hi) in Fortran positions (spec section 6.1)."""
    kf, kl = lo + start, hi + start
    n2, n3 = 3 * p - 1, 5 * p - 1
    jfda = ((kf + p - 2) // p) * p + 1
    jlda = (kl // p) * p - n3
    nfda = ((kf - 1) // p) * p + 1
    nlda = ((kl - 1) // p + 1) * p - n3
    if jlda < jfda:
        nlda = nfda
    if nlda <= nfda:
        return [(kf, kl, kf, kl)]
    windows = []
    for i in range(nfda, nlda + 1, p):
        if i == nfda:
            windows.append((kf, nfda + n2, kf, jfda + n3))
        elif i == nlda:
            windows.append((nlda + 2 * p, kl, jlda, kl))
        else:
            windows.append((i + 2 * p, i + 3 * p - 1, i, i + 5 * p - 1))
    return windows


@functools.lru_cache(maxsize=64)
def _max_windows(n: int, p: int, lo: int, hi: int) -> tuple[int, int]:
    """(most windows, most calendar years in one sigma range) of the extreme-value routine on [lo, hi], any start."""
    lists = [_xw_window_list(n, p, s, lo, hi) for s in range(1, p + 1)]
    return max(len(w) for w in lists), max((s1 - 1) // p - (s0 - 1) // p + 1 for w in lists for _, _, s0, s1 in w)


def _xw_windows(cfg: X11Config, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(window per sample, calendar years, sigma years) of the extreme-value routine on [lo, hi] (spec 6.1).

    The window index is -1 outside [lo, hi]. Every sigma range is a run of whole calendar years cut
    to [lo, hi], so it is given as year numbers: years (Y, P) holds the samples of each year (n:
    none), sigma years (windows, M) the years of each window's range (Y: none). Shapes are padded to
    what any ``start`` needs (so that ``start`` does not change them).
    """
    n, p, s = cfg.n, cfg.period, cfg.start
    windows = _xw_window_list(n, p, s, lo, hi)
    index = np.full(n, -1, dtype=np.int32)
    count, most = _max_windows(n, p, lo, hi)
    n_years = (n + p - 2) // p + 1
    t = np.arange(n_years)[:, None] * p + np.arange(p) - (s - 1)
    years = np.where((t >= 0) & (t < n), t, n).astype(np.int32)
    sigma_years = np.full((count, most), n_years, dtype=np.int32)
    for w, (a0, a1, s0, s1) in enumerate(windows):
        assert np.all(index[a0 - s : a1 - s + 1] == -1), "assign ranges overlap"
        index[a0 - s : a1 - s + 1] = w
        y0, y1 = (s0 - 1) // p, (s1 - 1) // p
        assert max(lo, y0 * p + 1 - s) == s0 - s and min(hi, y1 * p + p - s) == s1 - s, "not whole years"
        sigma_years[w, : y1 - y0 + 1] = np.arange(y0, y1 + 1)
    assert np.all(index[lo : hi + 1] >= 0) and np.all(index[:lo] == -1) and np.all(index[hi + 1 :] == -1)
    return index, years, sigma_years


def _msr_spans(n: int, p: int, start: int) -> list[int]:
    """Last samples e_0 > e_1 > ... of the MSR truncations: e_0 ends the last calendar year, spans of >= 5P."""
    e = ((n - 1 + start) // p) * p - start  # the last t < n with (t + start) % p == 0
    return list(range(e, 5 * p - 2, -p))


def _msr_layout(cfg: X11Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Layout of the MSR truncations (spec section 7).

    Returns (idx, count, fis, cs): idx is (P, K) sample indices of the columns of the longest span
    [0, e_0] (padded with n), e_0 the last sample that ends a calendar year; truncation k ends at
    e_0 - k P (only spans of >= 5P samples), so its column j is the first count[k, j] = count[0, j] - k
    values of column j; fis / cs (T, P) are the correction factors. T is padded (count 0) to the
    most any ``start`` needs.
    """
    n, p = cfg.n, cfg.period
    spans = _msr_spans(n, p, cfg.start)
    t_count = max(1, max(len(_msr_spans(n, p, s)) for s in range(1, p + 1)))
    kmax = max(1, (n + p - 1) // p)
    idx = np.full((p, kmax), n, dtype=np.int32)
    count = np.zeros((t_count, p), dtype=np.int32)
    fis = np.zeros((t_count, p))
    cs = np.zeros((t_count, p))
    if spans:
        for j in range(p):
            col = np.arange(j, spans[0] + 1, p)
            idx[j, : col.size] = col
    for k, e in enumerate(spans):
        for j in range(p):
            count[k, j] = (e - j) // p + 1
            big_n = int(count[k, j]) - 1
            if big_n >= 6:
                cs[k, j] = 1.732051 * big_n / (8.485281 + 1.732051 * (big_n - 6))
                fis[k, j] = 12.247449 * big_n / (73.239334 + 12.247449 * (big_n - 6))
            else:
                fis[k, j], cs[k, j] = _MSR_SMALL.get(big_n, (1.0, 1.0))
    return idx, count, fis, cs


#: Tic states of the automatic rule: index 0 is the initial value (spec sections 5.3-5.5).
_AUTO_TICS = (None, 1.0, 4.5, 0.001)


def _trend_operators(cfg: X11Config) -> dict[str, np.ndarray]:
    """Henderson candidates and the tables of the automatic rule (spec sections 5.3-5.5).

    Each candidate is a kernel (2r+1,) with end blocks (r, 2r) (:func:`_henderson_blocks`), r the
    largest half length, at least 11 where n allows (so every trend_ma <= 23 shares one shape).
    Fixed trend_ma: one candidate. Automatic: candidates 0..3 are N0 with Tic state 0..3
    (initial, 1.0, 4.5, 0.001), then (P = 12) H9 with Tic 1.0, then the high choice (23, or 7 for
    P = 4) with Tic 4.5; ``after_n0`` / ``after_high`` give the Tic state after those branches.
    """
    if cfg.trend_ma is not None:
        cands = [(cfg.trend_ma, cfg.tic)]
    else:
        cands = [(cfg.n0, t) for t in (cfg.tic,) + _AUTO_TICS[1:]]
        if cfg.period == 12:
            cands.append((9, 1.0))
        high_len = 7 if cfg.period == 4 else 23
        cands.append((high_len, 4.5))
    r = max(max(length for length, _ in cands) // 2, min(11, (cfg.n - 1) // 2))
    kernel, head, tail = (np.stack(v) for v in zip(*(_henderson_blocks(m, t, cfg.true7term, r) for m, t in cands)))
    ops = {
        "trend_kernel": kernel,
        "trend_head": head,
        "trend_tail": tail,
        "trend_len": np.array([length for length, _ in cands], dtype=np.int32),
    }
    if cfg.trend_ma is None:
        seven = not cfg.true7term
        ops["c0"] = henderson_weights(cfg.n0)
        ops["after_n0"] = np.full(4, 3, np.int32) if (cfg.n0 == 7 and seven) else np.arange(4, dtype=np.int32)
        ops["after_high"] = np.array(3 if (high_len == 7 and seven) else 2, dtype=np.int32)
    return ops


@dataclasses.dataclass(frozen=True)
class _Static:
    """What the compiled program depends on; everything else is data (so it does not recompile)."""

    n: int
    period: int
    auto_trend: bool
    msr: bool


def _prefixed(prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {f"{prefix}_{k}": v for k, v in arrays.items()}


@functools.lru_cache(maxsize=8)
def _operators(cfg: X11Config) -> dict[str, np.ndarray]:
    """All operators of one configuration as float64 / int / bool numpy arrays (cached per configuration).

    Sizes grow linearly with n: kernels and end blocks are fixed-size, index arrays are O(n).
    """
    n, h = cfg.n, cfg.h
    lo1, hi1 = h, n - 1 - h
    xw1, xw = _xw_windows(cfg, lo1, hi1), _xw_windows(cfg, 0, n - 1)
    ops: dict[str, np.ndarray] = {
        "ma": centred_ma_weights(cfg.period),
        **_prefixed("sf1", _seasfilt_columns(cfg, lo1, hi1, 1)),
        "sf1_src": _centring_source(cfg, lo1, hi1),
        "extend_src": _extend_source(n, cfg.period),
        **_prefixed("sf2", _seasfilt_columns(cfg, 0, n - 1, 2)),
        "sf2_src": _centring_source(cfg, 0, n - 1),
        "xw1_win": xw1[0],
        "xw1_years": xw1[1],
        "xw1_sig": xw1[2],
        "xw_win": xw[0],
        "xw_years": xw[1],
        "xw_sig": xw[2],
        "sig_lo": np.array(cfg.sigma_limits[0]),
        "sig_hi": np.array(cfg.sigma_limits[1]),
        **_trend_operators(cfg),
    }
    if cfg.has_msr:
        choices = [_seasfilt_columns(cfg, 0, n - 1, 2, c) for c in _MSR_FILTERS]
        ops.update(_prefixed("msr", {k: np.stack([c[k] for c in choices]) for k in choices[0]}))
        ops["msr_idx"], ops["msr_count"], ops["msr_fis"], ops["msr_cs"] = _msr_layout(cfg)
    return ops


# ------------------------------------------------------------------------------------------------
# Nonlinear parts (jnp; one series of shape (n,), vmapped by decompose)
# ------------------------------------------------------------------------------------------------
def _correlate(x: jax.Array, kernels: jax.Array) -> jax.Array:
    """Valid correlation of x (n,) with kernels (C, L): out[c, t] = sum_q kernels[c, q] x[t + q], (C, n - L + 1)."""
    out = jax.lax.conv_general_dilated(x[None, None, :], kernels[:, None, :], (1,), "VALID", precision=_HI)
    return out[0]


def _centred(x: jax.Array, kernel: jax.Array) -> jax.Array:
    """A centred symmetric MA of odd length 2a+1 on [a, n-1-a]; zero outside (no end weights)."""
    a = kernel.shape[-1] // 2
    return jnp.pad(_correlate(x, kernel[None])[0], (a, a))


def _banded(x: jax.Array, kernels: jax.Array, heads: jax.Array, tails: jax.Array) -> jax.Array:
    """Banded operators with end blocks (:func:`_henderson_blocks`) applied to x (n,): (C, n)."""
    r = heads.shape[-2]
    n = x.shape[-1]
    head = jnp.einsum("crm,m->cr", heads, x[: 2 * r], precision=_HI)
    tail = jnp.einsum("crm,m->cr", tails, x[n - 2 * r :], precision=_HI)
    return jnp.concatenate([head, _correlate(x, kernels), tail], axis=-1)


class _Layout(NamedTuple):
    """The columns of a range: idx (P, K) sample indices (n past a column's end), counts (P,) static,
    inv (n,) each sample's position in idx.reshape(-1) (P K: outside the range)."""

    idx: jax.Array
    counts: np.ndarray
    inv: jax.Array


def _layout(n: int, p: int, lo: int, hi: int) -> _Layout:
    """Columns of [lo, hi] (spec section 3.1), computed from iotas (no n-sized constant in the program)."""
    k_max = (hi - lo) // p + 1
    counts = np.array([(hi - lo - j) // p + 1 for j in range(p)], dtype=np.int32)
    t = lo + jnp.arange(p, dtype=jnp.int32)[:, None] + p * jnp.arange(k_max, dtype=jnp.int32)[None, :]
    rel = jnp.arange(n, dtype=jnp.int32) - lo
    inside = (rel >= 0) & (rel <= hi - lo)
    inv = jnp.where(inside, (rel % p) * k_max + rel // p, p * k_max)
    return _Layout(jnp.where(t <= hi, t, n), counts, inv)


def _inverse(columns: np.ndarray, n: int) -> np.ndarray:
    """For each sample, its position in ``columns.reshape(-1)`` (columns.size: not in any column)."""
    inv = np.full(n, columns.size, dtype=np.int32)
    flat = columns.reshape(-1)
    inv[flat[flat < n]] = np.nonzero(flat < n)[0]
    return inv


def _to_series(values: jax.Array, inv: jax.Array, outside: jax.Array) -> jax.Array:
    """Column values (P, K) back onto the series through the inverse index; ``outside`` elsewhere."""
    padded = jnp.concatenate([values.reshape(-1), jnp.zeros((1,), values.dtype)])
    return jnp.where(inv < values.size, padded[jnp.minimum(inv, values.size)], outside)


def _column_filter(x: jax.Array, layout: _Layout, cols: dict[str, jax.Array]) -> jax.Array:
    """The column filters of spec section 3.1 (data of :func:`_seasfilt_columns`) on x; zero outside the range."""
    counts = layout.counts
    k_max = layout.idx.shape[1]
    xc = jnp.concatenate([x, jnp.zeros((1,), x.dtype)])[layout.idx]  # (P, K), zeros past each column
    width = max(k_max, _COL_SPAN)
    xz = jnp.pad(xc, ((0, 0), (_COL_ENDS, _COL_ENDS + width - k_max)))
    kernel = cols["kernel"]
    mid = kernel[:, :1] * xz[:, :k_max]
    for q in range(1, 2 * _COL_ENDS + 1):  # 17 taps, whatever n is
        mid = mid + kernel[:, q : q + 1] * xz[:, q : q + k_max]
    head = jnp.einsum("prm,pm->pr", cols["head"], xz[:, _COL_ENDS : _COL_ENDS + _COL_SPAN], precision=_HI)
    tail_pos = np.maximum(counts[:, None] - _COL_SPAN + np.arange(_COL_SPAN) + _COL_ENDS, 0)
    tail = jnp.einsum("prm,pm->pr", cols["tail"], jnp.take_along_axis(xz, jnp.asarray(tail_pos), axis=1),
                      precision=_HI)
    pos = jnp.arange(k_max)[None, :]
    from_tail = pos - jnp.asarray(counts[:, None] - _COL_ENDS)
    tail_rows = jnp.take_along_axis(tail, jnp.clip(from_tail, 0, _COL_ENDS - 1), axis=1)
    head_rows = head[:, jnp.minimum(pos[0], _COL_ENDS - 1)]
    out = jnp.where(pos < _COL_ENDS, head_rows, jnp.where(from_tail >= 0, tail_rows, mid))
    mean = xc.sum(axis=1, keepdims=True) / jnp.asarray(counts[:, None], x.dtype)
    out = jnp.where(cols["stable"][:, None], mean, out)
    return _to_series(out, layout.inv, jnp.zeros_like(x))


def _seasfilt(x: jax.Array, ops: dict[str, jax.Array], cols: dict[str, jax.Array], src: jax.Array,
              lo: int, hi: int, period: int) -> jax.Array:
    """SeasFilt(X; [lo, hi]): column filters, then minus their centred MA with its end fill (spec 3.1, 3.3)."""
    n = x.shape[-1]
    s = _column_filter(x, _layout(n, period, lo, hi), cols)
    centre = _centred(s, ops["ma"])[src]
    t = jnp.arange(n)
    inside = (t >= lo) & (t <= hi)
    return jnp.where(inside, s - centre, 0)


def _columns(ops: dict[str, jax.Array], prefix: str) -> dict[str, jax.Array]:
    return {k: ops[f"{prefix}_{k}"] for k in ("kernel", "head", "tail", "stable")}


def extreme_weights(irr: jax.Array, window: Any, years: Any, sigma_years: Any, lo: Any, hi: Any) -> jax.Array:
    """Extreme-value weights of an additive irregular (spec section 6.2), one series of shape (n,).

    ``window`` (n,) int is each sample's assign window (-1: outside the range, weight 1).
    ``years`` (Y, P) int holds the samples of each calendar year (padding n) and ``sigma_years``
    (windows, M) int the years of each window's sigma range (padding Y); a sigma range is those
    years' samples inside the range. Sigma is the RMS about 0; pass 2 drops the pass-1 zeros;
    weights fall linearly from 1 at ``lo`` sigma to 0 at ``hi`` sigma; a window whose sigma is 0
    keeps its weights. All arguments may be traced.
    """
    window = jnp.asarray(window)
    in_range = window >= 0
    win = jnp.maximum(window, 0)
    years = jnp.asarray(years)
    sigma_years = jnp.asarray(sigma_years)
    lo = jnp.asarray(lo, irr.dtype)
    hi = jnp.asarray(hi, irr.dtype)
    d2 = irr * irr
    absd = jnp.abs(irr)
    zero = jnp.zeros((1,), irr.dtype)

    def window_sums(v: jax.Array) -> jax.Array:
        per_year = jnp.concatenate([v, zero])[years].sum(axis=1)
        return jnp.concatenate([per_year, zero])[sigma_years].sum(axis=1)

    def sigma(keep: jax.Array) -> jax.Array:
        keep = jnp.where(in_range, keep, 0).astype(irr.dtype)
        cnt = window_sums(keep)
        tot = window_sums(d2 * keep)
        return jnp.where(cnt > 0, jnp.sqrt(tot / jnp.maximum(cnt, 1)), 0.0)

    s1 = sigma(jnp.ones_like(irr))[win]
    ok1 = in_range & (s1 > 0)
    t1 = absd / jnp.where(ok1, s1, 1.0)
    w1 = jnp.where(ok1 & (t1 > hi), 0.0, 1.0).astype(irr.dtype)
    s2 = sigma(w1 != 0)[win]
    ok2 = in_range & (s2 > 0)
    t2 = absd / jnp.where(ok2, s2, 1.0)
    span = jnp.where(hi > lo, hi - lo, 1.0)
    w2 = jnp.where(t2 <= lo, w1, jnp.where(t2 <= hi, (hi - t2) / span, 0.0))
    return jnp.where(ok2, w2, w1).astype(irr.dtype)


def replace_extremes(x: jax.Array, weights: jax.Array, columns: np.ndarray, counts: np.ndarray) -> jax.Array:
    """SI replacement of spec section 6.3 on the range laid out by ``columns`` (P, K) / ``counts`` (P,).

    Each value with weight < 1 becomes (w x + sum of 4 nearest full-weight values of its column) /
    (4 + w): 2 on each side (more from one side when the other lacks), the first / last 4 of the
    column for its first / last two elements; the column mean (extremes included) when 4 are not
    found. ``columns`` (padding index n) and ``counts`` are static numpy arrays. The nearest
    full-weight values are read from each column's full values in rank order (linear in n).
    """
    columns = np.asarray(columns)
    layout = _Layout(jnp.asarray(columns), np.asarray(counts), jnp.asarray(_inverse(columns, x.shape[-1])))
    return _replace(x, weights, layout)


def _replace(x: jax.Array, weights: jax.Array, layout: _Layout) -> jax.Array:
    """:func:`replace_extremes` on a :class:`_Layout`."""
    n = x.shape[-1]
    k_max = layout.idx.shape[1]
    valid = layout.idx < n
    kcol = jnp.asarray(layout.counts)[:, None]
    xc = jnp.concatenate([x, jnp.zeros((1,), x.dtype)])[layout.idx]
    wc = jnp.concatenate([weights, jnp.ones((1,), x.dtype)])[layout.idx]
    full = valid & (wc >= 1)
    ave = jnp.where(valid, xc, 0).sum(axis=1, keepdims=True) / kcol.astype(x.dtype)
    # Each column's full values in order (rank 0, 1, ...), 4 empty slots on either side, flat.
    rows, width = xc.shape[0], k_max + 8
    fi = full.astype(jnp.int32)
    before = jnp.cumsum(fi, axis=1) - fi  # full values before each position
    total = fi.sum(axis=1, keepdims=True)
    after = total - before - fi
    base = jnp.arange(rows)[:, None] * width + 4
    slot = jnp.where(full, base + before, rows * width).reshape(-1)
    ranked = jnp.zeros(rows * width + 1, x.dtype).at[slot].set(xc.reshape(-1))

    def at_rank(rank: jax.Array) -> jax.Array:
        return ranked[(base + rank).reshape(-1)].reshape(rank.shape)

    nb = jnp.minimum(before, jnp.maximum(2, 4 - after))
    nf = 4 - nb
    mid_tot = sum(jnp.where(m <= nb, at_rank(before - m), 0) for m in range(4, 0, -1))
    mid_tot = mid_tot + sum(jnp.where((m <= nf) & (m <= after), at_rank(before + fi + m - 1), 0) for m in range(1, 5))
    mid_cnt = nb + jnp.minimum(nf, after)
    first_tot = sum(jnp.where(m < total, at_rank(jnp.full_like(total, m)), 0) for m in range(4))
    last_tot = sum(jnp.where(total - m >= 0, at_rank(total - m), 0) for m in range(4, 0, -1))
    first_cnt = last_cnt = jnp.minimum(total, 4)
    pos = jnp.arange(k_max)[None, :]
    first = pos <= 1
    last = (pos >= kcol - 2) & (pos >= 2)
    tot = jnp.where(first, first_tot, jnp.where(last, last_tot, mid_tot))
    cnt = jnp.where(first, first_cnt, jnp.where(last, last_cnt, mid_cnt))
    rep = jnp.where(cnt == 4, (wc * xc + tot) / (4 + wc), ave)
    new = jnp.where(valid & ~full, rep, xc)
    return _to_series(new, layout.inv, x)


def moving_seasonality_ratio(si: jax.Array, idx: Any, count: Any, fis: Any, cs: Any) -> jax.Array:
    """Global moving seasonality ratio of every MSR truncation (spec section 7); returns (T,).

    ``idx`` (P, K) holds the columns of the longest span, ``count`` (T, P) how many values of each
    column truncation k keeps, ``fis`` / ``cs`` (T, P) the correction factors, as built by
    ``_msr_layout`` (they may be traced); truncations with no columns give 999.99. A truncation's
    |diff| sums are a prefix sum over the part its end does not reach plus its last three terms,
    so all truncations together cost O(n).
    """
    p, k_max = idx.shape
    v = jnp.concatenate([si, jnp.zeros((1,), si.dtype)])[jnp.asarray(idx)]  # (P, K)
    c = jnp.asarray(count)
    m1 = v[:, :3].sum(axis=-1, keepdims=True) / 3.0

    def ma7(ext: jax.Array, width: int) -> jax.Array:
        s7 = jnp.zeros(ext.shape[:-1] + (width,), si.dtype)
        for off in range(7):
            s7 = s7 + ext[..., off : off + width]
        return s7 / 7.0

    # The 7-term MA with the m1 fill at the start and no end yet (valid up to 4 before a column's end).
    s7 = ma7(jnp.concatenate([jnp.broadcast_to(m1, (p, 3)), v, jnp.zeros((p, 3), si.dtype)], axis=1), k_max)
    cum_i = jnp.cumsum(jnp.abs(jnp.diff(v - s7, axis=-1)), axis=-1)
    cum_s = jnp.cumsum(jnp.abs(jnp.diff(s7, axis=-1)), axis=-1)
    # The end of truncation k: values c-7 .. c+2 with the m1 / m2 fills, MA at c-4 .. c-1.
    q = c[..., None] - 7 + jnp.arange(10)  # (T, P, 10)
    rows = jnp.arange(p)[None, :, None]
    near = v[rows, jnp.clip(q, 0, k_max - 1)]
    m2 = near[..., 4:7].sum(axis=-1, keepdims=True) / 3.0
    ext = jnp.where(q < 0, m1[None], jnp.where(q >= c[..., None], m2, near))
    s7_end = ma7(ext, 4)
    irr_end = near[..., 3:7] - s7_end
    ok = c >= 5
    at = jnp.clip(c - 5, 0, max(k_max - 2, 0))
    rows2 = jnp.arange(p)[None, :]
    di = jnp.where(ok, cum_i[rows2, at] + jnp.abs(jnp.diff(irr_end, axis=-1)).sum(axis=-1), 0)
    ds = jnp.where(ok, cum_s[rows2, at] + jnp.abs(jnp.diff(s7_end, axis=-1)).sum(axis=-1), 0)
    a = (di * jnp.asarray(fis, si.dtype)).sum(axis=-1)
    b = (ds * jnp.asarray(cs, si.dtype)).sum(axis=-1)
    bad = (b == 0) | (a > 999.0 * b)
    return jnp.where(bad, 999.99, a / jnp.where(b == 0, 1.0, b))


def _msr_choice(si: jax.Array, ops: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
    """MSR filter choice for D10: (code 0 = s3x3, 1 = s3x5, 2 = s3x9; the MSR value that decided it)."""
    count = ops["msr_count"]
    msr = moving_seasonality_ratio(si, ops["msr_idx"], count, ops["msr_fis"], ops["msr_cs"])
    code = jnp.where(msr <= 2.5, 0, jnp.where((msr >= 3.5) & (msr <= 5.5), 1, jnp.where(msr >= 6.5, 2, -1)))
    code = jnp.where(count.sum(axis=1) > 0, code, -1)  # padding truncations: keep looking
    code = jnp.concatenate([code, jnp.ones((1,), code.dtype)])  # span below 5 years: 3x5
    msr = jnp.concatenate([msr, jnp.full((1,), jnp.nan, si.dtype)])
    first = jnp.argmax(code >= 0)
    return code[first].astype(jnp.int32), msr[first]


def _trend(x: jax.Array, ops: dict[str, jax.Array], st: _Static, part: str, tic_state: jax.Array):
    """Trend(X; part) of spec section 5 with Tic persistence; returns (trend, length, I/C ratio, new Tic state)."""
    cands = _banded(x, ops["trend_kernel"], ops["trend_head"], ops["trend_tail"])
    lengths = ops["trend_len"]
    if not st.auto_trend:
        return cands[0], lengths[0], jnp.asarray(jnp.nan, x.dtype), tic_state
    n, p = st.n, st.period
    n0 = p + 1 if p % 2 == 0 else p
    a = n0 // 2
    c0 = _centred(x, ops["c0"])
    i0 = x - c0
    num = jnp.abs(jnp.diff(i0[a : n - a])).sum()
    den = jnp.abs(jnp.diff(c0[a : n - a])).sum()
    ratio = jnp.where(den == 0, 999.0, num / jnp.where(den == 0, 1.0, den))
    r = ratio * 12.0 / p
    low = r < 1.0
    use_n0 = (r >= 1.0) if part == "B" else ((r >= 1.0) & (r < 3.5))
    high = ~use_n0 & ~low
    after_n0 = ops["after_n0"][tic_state]
    if p == 12:  # H9 with Tic := 1.0 (state 1)
        low_cand, after_low = 4, 1
    else:  # N0, Tic unchanged
        low_cand, after_low = tic_state, after_n0
    high_cand = lengths.shape[0] - 1
    cand = jnp.where(high, high_cand, jnp.where(low, low_cand, tic_state))
    new_state = jnp.where(high, ops["after_high"], jnp.where(low, after_low, after_n0))
    return cands[cand], lengths[cand], r, new_state.astype(jnp.int32)


class _Filters:
    """The filters that the B, C and D parts of one series share (spec section 8), on its ``n`` points
    and half period ``h``: Omega1 (the points h..n-1-h), the seasonal filters of stage 1 (on
    Omega1) and stage 2 (the full span), the extreme-value weights and the trend, whose Henderson
    choice (Tic) carries from part to part; each trend's length and I/C ratio are kept in order."""

    def __init__(self, ops: dict[str, jax.Array], st: _Static) -> None:
        self.ops, self.st = ops, st
        n, self.h = st.n, st.period // 2
        self.lo, self.hi = ops["sig_lo"], ops["sig_hi"]
        self.omega1 = (jnp.arange(n) >= self.h) & (jnp.arange(n) <= n - 1 - self.h)
        self.xw1 = (ops["xw1_win"], ops["xw1_years"], ops["xw1_sig"])
        self.xw = (ops["xw_win"], ops["xw_years"], ops["xw_sig"])
        self.col1 = _layout(n, st.period, self.h, n - 1 - self.h)
        self.col = _layout(n, st.period, 0, n - 1)
        self.tic = jnp.asarray(0, jnp.int32)
        self.lens: list[jax.Array] = []
        self.ratios: list[jax.Array] = []

    def trend(self, x: jax.Array, part: str) -> jax.Array:
        """Trend(X; part), the Tic state carried on."""
        out, length, r, self.tic = _trend(x, self.ops, self.st, part, self.tic)
        self.lens.append(length)
        self.ratios.append(r)
        return out

    def omega1_only(self, x: jax.Array) -> jax.Array:
        return jnp.where(self.omega1, x, 0)

    def sf1(self, x: jax.Array) -> jax.Array:
        """Stage-1 seasonal filter on Omega1."""
        n = self.st.n
        return _seasfilt(x, self.ops, _columns(self.ops, "sf1"), self.ops["sf1_src"], self.h, n - 1 - self.h, self.st.period)

    def sf1_ext(self, x: jax.Array) -> jax.Array:
        """Stage 1, extended to the full span (spec section 3.4)."""
        return self.sf1(x)[self.ops["extend_src"]]

    def sf2(self, x: jax.Array, cols: dict[str, jax.Array] | None = None) -> jax.Array:
        """Stage-2 seasonal filter on the full span (``cols``: another filter's columns, as MSR's)."""
        return _seasfilt(x, self.ops, cols or _columns(self.ops, "sf2"), self.ops["sf2_src"], 0, self.st.n - 1, self.st.period)

    def weights(self, irr: jax.Array, stage1: bool = False) -> jax.Array:
        """Extreme-value weights of an irregular (stage 1: on Omega1's windows)."""
        return extreme_weights(irr, *(self.xw1 if stage1 else self.xw), self.lo, self.hi)


def _part_b(y: jax.Array, f: _Filters, t: dict[str, jax.Array]) -> None:
    """Tables B1-B20 and C1 (spec section 8, part B: preliminary weights of the extremes) into ``t``."""
    ops = f.ops
    t["b1"] = y
    t["b2"] = _centred(y, ops["ma"])
    t["b3"] = f.omega1_only(y - t["b2"])
    s_pre = f.sf1(t["b3"])
    w = f.weights(f.omega1_only(t["b3"] - s_pre), stage1=True)
    t["b4"] = _replace(t["b3"], w, f.col1)
    t["b5"] = f.sf1_ext(t["b4"])
    t["b6"] = y - t["b5"]
    t["b7"] = f.trend(t["b6"], "B")
    t["b8"] = y - t["b7"]
    s_pre = f.sf2(t["b8"])
    w = f.weights(t["b8"] - s_pre)
    t["b9"] = _replace(t["b8"], w, f.col)
    t["b10"] = f.sf2(t["b9"])
    t["b11"] = y - t["b10"]
    t["b13"] = t["b11"] - t["b7"]
    t["b17"] = f.weights(t["b13"])
    t["b20"] = t["b13"] * (1 - t["b17"])
    t["c1"] = y - t["b20"]


def _part_c(y: jax.Array, f: _Filters, t: dict[str, jax.Array]) -> None:
    """Tables C2-C20 and D1 (spec section 8, part C: final weights of the extremes) into ``t``."""
    t["c2"] = _centred(t["c1"], f.ops["ma"])
    t["c4"] = f.omega1_only(t["c1"] - t["c2"])
    t["c5"] = f.sf1_ext(t["c4"])
    t["c6"] = t["c1"] - t["c5"]
    t["c7"] = f.trend(t["c6"], "C")
    t["c9"] = t["c1"] - t["c7"]
    t["c10"] = f.sf2(t["c9"])
    t["c11"] = y - t["c10"]
    t["c13"] = t["c11"] - t["c7"]
    t["c17"] = f.weights(t["c13"])
    t["c20"] = t["c13"] * (1 - t["c17"])
    t["d1"] = y - t["c20"]


def _part_d(y: jax.Array, f: _Filters, t: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
    """Tables D2-D13 (spec section 8, part D: the final components, D10 by the MSR's filter where
    ``st.msr``) into ``t``; returns (the MSR code, its value; -1 and NaN without MSR)."""
    ops = f.ops
    t["d2"] = _centred(t["d1"], ops["ma"])
    t["d4"] = f.omega1_only(t["d1"] - t["d2"])
    t["d5"] = f.sf1_ext(t["d4"])
    t["d6"] = t["d1"] - t["d5"]
    t["d7"] = f.trend(t["d6"], "D")
    si = t["d1"] - t["d7"]
    t["d8"] = y - t["d7"]
    t["d9"] = jnp.where(t["c20"] != 0, si, jnp.nan)
    if f.st.msr:
        code, msr = _msr_choice(si, ops)
        t["d10"] = f.sf2(si, {k: v[code] for k, v in _columns(ops, "msr").items()})
    else:
        code, msr = jnp.asarray(-1, jnp.int32), jnp.asarray(jnp.nan, y.dtype)
        t["d10"] = f.sf2(si)
    t["d12"] = f.trend(t["d1"] - t["d10"], "D")
    t["d11"] = y - t["d10"]
    t["d13"] = t["d11"] - t["d12"]
    return code, msr


def _x11_single(y: jax.Array, ops: dict[str, jax.Array], st: _Static) -> dict[str, jax.Array]:
    """The B, C, D table sequence of spec section 8 for one series (additive): the tables (those on
    Omega1 NaN outside it), D10 one year ahead, the trends' lengths and I/C ratios, the MSR code and value."""
    f = _Filters(ops, st)
    t: dict[str, jax.Array] = {}
    _part_b(y, f, t)
    _part_c(y, f, t)
    code, msr = _part_d(y, f, t)
    nan = jnp.asarray(jnp.nan, y.dtype)
    for k in _OMEGA1_TABLES:
        t[k] = jnp.where(f.omega1, t[k], nan)
    n, p = st.n, st.period
    d10 = t["d10"]
    ahead = d10[n - p : n] + 0.5 * (d10[n - p : n] - d10[n - 2 * p : n - p])
    return {
        "tables": t,
        "ahead": ahead,
        "lengths": jnp.stack(f.lens).astype(jnp.int32),
        "ratios": jnp.stack(f.ratios),
        "msr_code": code,
        "msr": msr,
    }


# ------------------------------------------------------------------------------------------------
# Public entry point
# ------------------------------------------------------------------------------------------------


@flax.struct.dataclass
class X11Result:
    """Additive X-11 decomposition; every array has the leading batch shape of the input series."""

    seasonal: jax.Array
    """(..., n) D10, final seasonal component."""
    adjusted: jax.Array
    """(..., n) D11 = y - D10, seasonally adjusted series."""
    trend: jax.Array
    """(..., n) D12, final Henderson trend-cycle (computed from D1 - D10)."""
    irregular: jax.Array
    """(..., n) D13 = D11 - D12."""
    seasonal_ahead: jax.Array
    """(..., P) year-ahead seasonal values S[n..n+P-1] (spec section 3.5)."""
    tables: dict
    """All tables of spec section 8 by lower-case name (TABLE_NAMES), each (..., n); Omega1-only
    tables (b2 b3 b4 c2 c4 d2 d4) are NaN outside [h, n-1-h]; d9 is NaN where C20 = 0."""
    trend_lengths: jax.Array
    """(..., 4) int Henderson length used for B7, C7, D7, D12."""
    ic_ratios: jax.Array
    """(..., 4) rescaled I/C ratio r of each automatic trend call (NaN with a fixed trend_ma)."""
    msr_filter: jax.Array
    """(...) int, D10's MSR choice as the 3xN middle number (3, 5 or 9); -1 without msr."""
    msr: jax.Array
    """(...) the moving seasonality ratio that decided msr_filter (NaN: none decided / no msr)."""
    period: int = flax.struct.field(pytree_node=False, default=12)
    """P of the decomposition."""


def _resolve_config(
    n: int,
    period: Any,
    seasonal_ma: Any,
    trend_ma: Any,
    sigma_limits: Any,
    start: Any,
    trend_ic: Any,
    true7term: bool,
) -> X11Config:
    if isinstance(period, bool) or not isinstance(period, (int, np.integer)) or period < 2:
        raise ValueError(f"x11.decompose: period must be an integer >= 2, got {period!r}")
    p = int(period)
    if n < 3 * p:
        raise ValueError(
            f"x11.decompose: y needs at least 3 full periods of data (3 * period = {3 * p} samples) "
            f"along its last axis, got n = {n}"
        )
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or not 1 <= start <= p:
        raise ValueError(f"x11.decompose: start must be an integer calendar position 1..period ({p}), got {start!r}")
    if isinstance(seasonal_ma, str):
        names = (seasonal_ma,) * p
    else:
        names = tuple(seasonal_ma)
        if len(names) != p:
            raise ValueError(
                f"x11.decompose: seasonal_ma must be one filter name or a sequence of period = {p} names, "
                f"got {len(names)} names"
            )
    for s in names:
        if s not in FILTER_NAMES:
            raise ValueError(f"x11.decompose: seasonal_ma has unknown filter {s!r}; expected one of {FILTER_NAMES}")
    years = math.ceil((start + n - 1) / p)
    if years < 20:
        names = tuple("stable" if s == "s3x15" else s for s in names)
    if trend_ma is not None:
        if isinstance(trend_ma, bool) or not isinstance(trend_ma, (int, np.integer)):
            raise ValueError(f"x11.decompose: trend_ma must be an odd integer or None, got {trend_ma!r}")
        trend_ma = int(trend_ma)
        if trend_ma < 3 or trend_ma % 2 == 0 or trend_ma > 101 or trend_ma > n:
            raise ValueError(
                f"x11.decompose: trend_ma must be an odd integer in 3..min(101, n = {n}), got {trend_ma}"
            )
    elif trend_ic is not None:
        raise ValueError("x11.decompose: trend_ic needs a fixed trend_ma (X-13 rejects trendic with automatic trendma)")
    else:
        need = 7 if p == 4 else max(23, p + 1)
        if n < need:
            raise ValueError(
                f"x11.decompose: trend_ma=None needs at least {need} samples for period {p} (the automatic "
                f"rule can pick a {need}-term Henderson), got n = {n}; give trend_ma explicitly"
            )
    try:
        lo, hi = (float(v) for v in sigma_limits)
    except (TypeError, ValueError):
        msg = f"x11.decompose: sigma_limits must be a pair (lo, hi) of floats, got {sigma_limits!r}"
        raise ValueError(msg) from None
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"x11.decompose: sigma_limits must satisfy 0 < lo <= hi, got {(lo, hi)}")
    if trend_ic is not None:
        tic = float(trend_ic)
        if not (tic > 0 and math.isfinite(tic)):
            raise ValueError(f"x11.decompose: trend_ic must be a positive float, got {trend_ic!r}")
    else:
        k = trend_ma or 0
        tic = 3.5
        if 0 < k <= 9:
            tic = 1.0
        if k > 13:
            tic = 4.5
        if p == 4 and k <= 5:
            tic = 0.001
        if p == 4 and k >= 7:
            tic = 4.5
    return X11Config(
        n=n,
        period=p,
        start=int(start),
        seasonal=names,
        trend_ma=trend_ma,
        tic=tic,
        sigma_limits=(lo, hi),
        true7term=bool(true7term),
    )


@functools.lru_cache(maxsize=8)
def _device_operators(cfg: X11Config, dtype: str) -> dict[str, jax.Array]:
    """The operators of ``cfg`` as device arrays: floats in ``dtype`` (cached per configuration and dtype)."""
    out = {}
    for k, v in _operators(cfg).items():
        if v.dtype == np.float64:
            out[k] = jnp.asarray(v, dtype=dtype)
        elif v.dtype == bool:
            out[k] = jnp.asarray(v)
        else:
            out[k] = jnp.asarray(v, dtype=jnp.int32)
    return out


@functools.partial(jax.jit, static_argnames=("st",))
def _decompose_jit(y: jax.Array, ops: dict[str, jax.Array], st: _Static) -> dict[str, Any]:
    batch = y.shape[:-1]
    flat = y.reshape((-1, st.n))
    out = jax.vmap(lambda s: _x11_single(s, ops, st))(flat)
    return jax.tree_util.tree_map(lambda a: a.reshape(batch + a.shape[1:]), out)


def decompose(
    y: Any,
    period: int,
    *,
    seasonal_ma: str | Sequence[str] = "s3x5",
    trend_ma: int | None = 13,
    sigma_limits: tuple[float, float] = (1.5, 2.5),
    start: int = 1,
    trend_ic: float | None = None,
    true7term: bool = False,
) -> X11Result:
    """Additive X-11 decomposition of ``y`` (shape (..., n)) with period ``period`` (any integer >= 2).

    Args:
      y: series along the last axis, any leading batch axes; float32 or float64 (ints become floats).
      period: P, samples per cycle ("year"); X-13 itself runs only P = 4 and 12.
      seasonal_ma: one of FILTER_NAMES, or a sequence of P names (one per calendar period 1..P).
        "x11default" and "msr" use 3x3 then 3x5; "msr" picks D10's filter by the MSR rule.
      trend_ma: odd Henderson length (3..101, <= n), or None for X-13's automatic I/C choice.
      sigma_limits: (lo, hi) extreme-value limits in sigmas, 0 < lo <= hi.
      start: calendar position (1..P) of the first sample (4 = a monthly series starting in April).
      trend_ic: Musgrave I/C class value for the end weights (X-13 ``trendic``); default from trend_ma.
      true7term: X-13 ``true7term``; False makes a 7-term Henderson use 5-term end filters.

    Returns:
      X11Result with seasonal (D10), adjusted (D11), trend (D12), irregular (D13) and all tables.

    Jit- and vmap-compatible in ``y``; the other arguments are static (Python values).
    Raises ValueError for bad arguments and, when ``y`` is concrete, for non-finite values.
    """
    if not isinstance(y, jax.core.Tracer):
        arr = np.asarray(y)
        if arr.ndim < 1:
            raise ValueError(f"x11.decompose: y must have shape (..., n), got a scalar of shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
            raise ValueError(f"x11.decompose: y must be real numbers, got dtype {arr.dtype}")
        if arr.size and not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))[0]
            raise ValueError(f"x11.decompose: y must be finite; found {arr[tuple(bad)]} at index {tuple(bad.tolist())}")
    y = jnp.asarray(y)
    if y.ndim < 1:
        raise ValueError(f"x11.decompose: y must have shape (..., n), got shape {y.shape}")
    if not jnp.issubdtype(y.dtype, jnp.floating):
        y = y.astype(jnp.result_type(float))
    cfg = _resolve_config(int(y.shape[-1]), period, seasonal_ma, trend_ma, sigma_limits, start, trend_ic, true7term)
    ops = _device_operators(cfg, str(y.dtype))
    out = _decompose_jit(y, ops, _Static(cfg.n, cfg.period, cfg.trend_ma is None, cfg.has_msr))
    t = out["tables"]
    msr_filter = jnp.where(out["msr_code"] < 0, -1, jnp.asarray([3, 5, 9])[jnp.maximum(out["msr_code"], 0)])
    return X11Result(
        seasonal=t["d10"],
        adjusted=t["d11"],
        trend=t["d12"],
        irregular=t["d13"],
        seasonal_ahead=out["ahead"],
        tables=t,
        trend_lengths=out["lengths"],
        ic_ratios=out["ratios"],
        msr_filter=msr_filter,
        msr=out["msr"],
        period=cfg.period,
    )
