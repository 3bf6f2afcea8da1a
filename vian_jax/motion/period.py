"""Gait period of a foot-trajectory clip, and the resampling that gives X-11 an integer period.

Paper ("Motion Adaptor"): "The period is the X11 input parameter, which is calculated from the
average peak distance of animal videos." :func:`peak_distance_period` implements that rule;
:func:`autocorr_period` is an independent cross-check; :func:`estimate_period` combines both and
refuses clips whose period cannot be trusted (:class:`PeriodError`).

X-11 works on a series with an integer number of samples per cycle. A video clip at ``fps`` frames
per second with a gait period of ``p`` frames (a real number) is resampled on the uniform time grid
``t_k = k * p / P`` (frames), ``P = max(min_samples, ceil(p))``, so that one cycle spans exactly ``P``
samples (:func:`resample_to_period`); the decomposition is mapped back onto the original frames
(:func:`resample_from_period`). Both use a not-a-knot cubic spline along the time axis.
:func:`decompose_on_frames` chains resample -> X-11 -> map back.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.interpolate
import scipy.ndimage
import scipy.signal

#: Estimates that differ from the reconciled period by more than this fraction do not support it;
#: a period that no second estimate supports is refused.
DEFAULT_AGREEMENT = 0.15
#: Peak-to-peak interval CV above which the paper's mean peak distance is not trusted (it still is
#: reported). Real animals vary from stride to stride: on side views of the dog mocap takes' walking
#: and trotting segments the pooled interval CV reaches 0.30 where the period is still clear
#: (docs/reference.md); twice that is a peak detector counting noise or missing half the cycles.
DEFAULT_MAX_INTERVAL_CV = 0.6
#: The fewest gait cycles a clip must hold (paper: "several motion cycles"; X-11 needs 3 years).
MIN_CYCLES = 3.0
#: A fold coherence below this (fraction of the foot motion that repeats with the period) is refused.
MIN_CONFIDENCE = 0.3
#: A fold at twice the period that explains more than this fraction of what the fold at the period
#: leaves unexplained means alternate cycles differ (ambiguous: refused). Side views of the dog mocap
#: takes' walks and trots give at most 0.04 (docs/reference.md).
MAX_ALTERNATION = 0.3
#: Phase bins of :func:`fold_coherence` and cycles per window over which it folds.
FOLD_BINS = 16
FOLD_WINDOW_CYCLES = 8.0
#: Finite runs shorter than this many frames are left out of the peak search.
MIN_RUN = 5
#: Step cycles (:func:`step_cycles`) are clear when their intervals vary by at most this much (CV):
#: the real mouse on a beam, whose fold coherence is low (Mouse15: 0.24), gives 0.20; the dog mocap's
#: walking and trotting side views reach a pooled peak-interval CV of 0.30 where the period is clear.
MAX_STEP_CV = 0.3


class PeriodError(ValueError):
    """A clip whose gait period cannot be measured or trusted."""


@dataclasses.dataclass(frozen=True)
class PeakPeriod:
    """Result of :func:`peak_distance_period`."""

    period: float
    """Mean distance between consecutive peaks, pooled over all series [frames] (the paper's rule)."""
    peaks: tuple
    """Per series, the sorted frame indices of its peaks."""
    interval_cv: float
    """Coefficient of variation (std / mean) of all peak-to-peak intervals."""
    n_intervals: int
    """Number of peak-to-peak intervals pooled into the mean."""
    median: float = float("nan")
    """Median of the same intervals [frames]."""
    times: tuple = ()
    """Per series, the peaks refined to sub-frame times by a parabola [frames]."""
    intervals: tuple = ()
    """Per series, its peak-to-peak intervals inside finite runs [frames]."""


@dataclasses.dataclass(frozen=True)
class StepCycles:
    """Result of :func:`step_cycles`: the feet's own step cycles."""

    period: float
    """Median step cycle over all feet [frames]; NaN without one."""
    cv: float
    """Coefficient of variation of all step cycles."""
    n_steps: int
    """Step cycles pooled."""
    per_foot: tuple
    """Per foot, its median step cycle [frames] (NaN: fewer than two)."""
    clear: bool
    """Each foot shows at least two step cycles, their CV is at most :data:`MAX_STEP_CV` and each
    foot's median lies within the agreement of the pooled one."""

    def describe(self) -> str:
        if not np.isfinite(self.period):
            return "the feet's step cycles: none found"
        feet = ", ".join(f"{p:.2f}" for p in self.per_foot)
        why = "" if self.clear else f", not clear (expected CV <= {MAX_STEP_CV:g} and each foot's median within the agreement)"
        return (f"the feet's step cycles: median {self.period:.2f} frames over {self.n_steps} steps (per foot {feet}), "
                f"CV {self.cv:.2f}{why}")


def step_cycles(forward: np.ndarray, *, prominence: float = 0.3, smooth: int = 3, agreement: float = DEFAULT_AGREEMENT) -> StepCycles:
    """Each foot's step cycles from its forward position relative to the body, ``forward`` (T, F)
    (NaN where unseen): a foot is furthest forward at its touch-down and furthest back at its
    lift-off, once per step, so the intervals between successive peaks of x (touch-downs) and of -x
    (lift-offs) (:func:`peak_distance_period`, finite runs of :data:`MIN_RUN` frames) are its step
    cycles. Unlike the fold (:func:`fold_coherence`) this does not ask each cycle to repeat the
    mean cycle's shape: an animal that slows and speeds up from step to step still shows them.
    """
    x = np.asarray(forward, dtype=np.float64).reshape(np.shape(forward)[0], -1)
    pk = peak_distance_period(np.concatenate([x, -x], axis=1), prominence=prominence, smooth=smooth)
    F = x.shape[1]
    feet = [np.concatenate([pk.intervals[i], pk.intervals[F + i]]) if pk.intervals else np.zeros(0) for i in range(F)]
    ints = np.concatenate(feet + [np.zeros(0)])
    per_foot = tuple(float(np.median(f)) if f.size >= 2 else float("nan") for f in feet)
    if ints.size == 0:
        return StepCycles(float("nan"), float("nan"), 0, per_foot, False)
    med = float(np.median(ints))
    cv = float(ints.std() / ints.mean()) if ints.size > 1 else float("nan")
    clear = (all(np.isfinite(per_foot)) and cv <= MAX_STEP_CV
             and all(abs(p - med) <= agreement * med for p in per_foot))
    return StepCycles(med, cv, int(ints.size), per_foot, bool(clear))


@dataclasses.dataclass(frozen=True)
class PeriodEstimate:
    """Result of :func:`estimate_period`: the gait period of one clip."""

    frames: float
    """The period [frames]: the fold-coherence optimum the other estimates support (or as given)."""
    seconds: float
    """The same in seconds (``frames / fps``)."""
    acf_frames: float
    """Period from the autocorrelation [frames]."""
    fps: float
    """Frame rate of the clip [1/s]."""
    n_cycles: float
    """Cycles in the clip: ``(T - 1) / frames``."""
    interval_cv: float
    """Coefficient of variation of the peak-to-peak intervals."""
    n_intervals: int
    """Peak-to-peak intervals pooled into ``peak_frames``."""
    peak_frames: float = float("nan")
    """The paper's rule: mean peak distance [frames]."""
    median_frames: float = float("nan")
    """Median peak distance [frames]."""
    fold_frames: float = float("nan")
    """Period of the most coherent fold [frames] (:func:`fold_period`)."""
    confidence: float = float("nan")
    """Fold coherence at ``frames``: the fraction of the detrended foot motion that repeats with
    this period (chance-corrected R^2 of the phase-binned means, 0 = none, 1 = all)."""
    supported_by: tuple = ()
    """Names of the estimates within the agreement of ``frames``."""
    given: bool = False
    """True when the period was passed by the user, not measured."""
    step_frames: float = float("nan")
    """The feet's median step cycle [frames] (:func:`step_cycles`); NaN where not measured."""
    by_steps: bool = False
    """True when the fold was not coherent enough and the feet's clear step cycles gave ``frames``."""

    def candidates(self) -> dict:
        """Every estimate by name [frames]."""
        return {
            "fold": self.fold_frames,
            "peak_mean": self.peak_frames,
            "peak_median": self.median_frames,
            "autocorrelation": self.acf_frames,
            **({"step_cycles": self.step_frames} if np.isfinite(self.step_frames) else {}),
        }


def detrend_linear(y: np.ndarray) -> np.ndarray:
    """``y`` (T, ...) minus its least-squares straight line along axis 0, per column."""
    y = np.asarray(y, dtype=np.float64)
    return scipy.signal.detrend(y, axis=0, type="linear")


def _columns(series: np.ndarray) -> np.ndarray:
    s = np.asarray(series, dtype=np.float64)
    if s.ndim == 1:
        s = s[:, None]
    return s.reshape(s.shape[0], -1)


def finite_runs(mask: np.ndarray, min_length: int = 1) -> list[tuple[int, int]]:
    """[start, stop) of every run of True in ``mask`` (T,) at least ``min_length`` long."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]]).astype(np.int8)
    d = np.diff(m)
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)) if b - a >= min_length]


def detrend_runs(y: np.ndarray, min_length: int = 2) -> np.ndarray:
    """``y`` (T,) with NaN gaps: each finite run of at least ``min_length`` frames minus its own
    straight line (:func:`detrend_linear`); NaN elsewhere."""
    y = np.asarray(y, dtype=np.float64)
    out = np.full_like(y, np.nan)
    for a, b in finite_runs(np.isfinite(y), min_length):
        out[a:b] = detrend_linear(y[a:b])
    return out


def _smooth(y: np.ndarray, smooth: int) -> np.ndarray:
    if smooth <= 1:
        return y
    k = np.ones(smooth) / smooth
    pad = smooth // 2
    return np.convolve(np.pad(y, pad, mode="edge"), k, mode="valid")[: len(y)]


def _parabola_vertex(y: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Sub-sample position of the extrema at indices ``k`` of ``y`` (vertex of the parabola through
    k - 1, k, k + 1; k itself at the ends or where the three are collinear)."""
    k = np.asarray(k, dtype=np.int64)
    out = k.astype(np.float64)
    inner = (k > 0) & (k < len(y) - 1)
    a, b, c = y[k[inner] - 1], y[k[inner]], y[k[inner] + 1]
    den = a - 2.0 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(den != 0, 0.5 * (a - c) / den, 0.0)
    out[inner] += np.clip(shift, -0.5, 0.5)
    return out


def find_cycle_peaks(
    y: np.ndarray, *, prominence: float = 0.3, smooth: int = 3, scale: float | None = None
) -> np.ndarray:
    """Frame indices of the peaks of one series ``y`` (T,): one peak per cycle of a clean gait.

    The series is linearly detrended and smoothed with a centred ``smooth``-frame moving average
    (1: none); a peak is a local maximum whose prominence is at least ``prominence`` times
    ``scale`` (default: the series' robust range, 5th to 95th percentile), so that noise ripples on
    a flat stance do not count.
    """
    y = _smooth(detrend_linear(np.asarray(y, dtype=np.float64)), smooth)
    if scale is None:
        lo, hi = np.percentile(y, [5.0, 95.0])
        scale = hi - lo
    if not scale > 0:
        return np.zeros((0,), dtype=np.int64)
    peaks, _ = scipy.signal.find_peaks(y, prominence=prominence * scale)
    return peaks.astype(np.int64)


def peak_distance_period(series: np.ndarray, *, prominence: float = 0.3, smooth: int = 3) -> PeakPeriod:
    """The paper's gait period: the mean distance between peaks of the foot trajectories [frames].

    ``series`` is (T,) or (T, k...) (e.g. every foot's forward and height series), NaN where a
    point is missing. Each finite run of each column (at least :data:`MIN_RUN` frames) is searched
    for peaks by :func:`find_cycle_peaks`, with the prominence relative to the column's robust range
    over all its runs; peaks are refined to sub-frame times by a parabola through the smoothed
    series. All peak-to-peak intervals inside runs are pooled: period = sum of intervals / their
    number. A column with no run holding two peaks contributes nothing; if none does, the period is
    NaN.
    """
    cols = _columns(series)
    peaks, times, intervals, per_series = [], [], [], []
    for j in range(cols.shape[1]):
        y = detrend_runs(cols[:, j], MIN_RUN)
        runs = finite_runs(np.isfinite(y), MIN_RUN)
        if not runs:
            peaks.append(np.zeros((0,), dtype=np.int64))
            times.append(np.zeros((0,)))
            per_series.append(np.zeros((0,)))
            continue
        sm = {ab: _smooth(y[ab[0] : ab[1]], smooth) for ab in runs}
        lo, hi = np.percentile(np.concatenate(list(sm.values())), [5.0, 95.0])
        pk, tm, iv = [], [], []
        for (a, b), s in sm.items():
            k = find_cycle_peaks(s, prominence=prominence, smooth=1, scale=hi - lo) if hi > lo else np.zeros(0, np.int64)
            t = _parabola_vertex(s, k) + a
            pk.append(k + a)
            tm.append(t)
            iv.append(np.diff(t))
        peaks.append(np.concatenate(pk))
        times.append(np.concatenate(tm))
        per_series.append(np.concatenate(iv))
        intervals += iv
    ints = np.concatenate(intervals + [np.zeros((0,))])
    if ints.size == 0:
        return PeakPeriod(float("nan"), tuple(peaks), float("nan"), 0, float("nan"), tuple(times), tuple(per_series))
    mean = float(ints.mean())
    cv = float(ints.std() / mean) if ints.size > 1 else 0.0
    return PeakPeriod(mean, tuple(peaks), cv, int(ints.size), float(np.median(ints)), tuple(times), tuple(per_series))


def autocorrelation(y: np.ndarray) -> np.ndarray:
    """Biased, normalized autocorrelation of ``y`` (T,) after linear detrending: r[0] = 1, lags 0..T-1.

    NaN samples are gaps: each finite run is detrended on its own and the products are summed over
    the pairs where both samples exist, divided by the number of finite samples (so the estimate
    decays with the lag as the biased one does, and the fundamental period gives the highest peak).
    """
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(y)
    y = detrend_linear(y) if ok.all() else np.nan_to_num(detrend_runs(y))
    n = len(y)
    f = np.fft.rfft(y, 2 * n)
    r = np.fft.irfft(f * np.conj(f), 2 * n)[:n]
    return r / r[0] if r[0] > 0 else np.zeros(n)


def autocorr_period(series: np.ndarray, *, max_lag: int | None = None, ratio: float = 0.8) -> float:
    """Gait period from the autocorrelation [frames] (cross-check of :func:`peak_distance_period`).

    The normalized autocorrelations of all columns of ``series`` (T, k...) are averaged; among its
    local maxima after the first zero crossing, up to ``max_lag`` (default T // 2), the period is the
    first whose height is at least ``ratio`` times the highest (on a long steady clip the maxima at
    one, two, three periods are almost equally high, and the highest may be a multiple), refined by
    a parabola through the three samples around it. NaN when there is none.
    """
    cols = _columns(series)
    n = cols.shape[0]
    r = np.mean([autocorrelation(cols[:, j]) for j in range(cols.shape[1])], axis=0)
    max_lag = n // 2 if max_lag is None else min(int(max_lag), n - 2)
    below = np.nonzero(r[1 : max_lag + 1] < 0.0)[0]
    if below.size == 0:
        return float("nan")
    first = int(below[0]) + 1
    lags = np.arange(max(first, 1), max_lag + 1)
    lags = lags[(r[lags] >= r[lags - 1]) & (r[lags] >= r[lags + 1])]
    if lags.size == 0 or not r[lags].max() > 0:
        return float("nan")
    k = int(lags[np.nonzero(r[lags] >= ratio * r[lags].max())[0][0]])
    return float(_parabola_vertex(r, np.array([k]))[0])


def _standardized(cols: np.ndarray) -> np.ndarray:
    """Columns detrended run by run and divided by their standard deviation (NaN kept)."""
    out = np.stack([detrend_runs(cols[:, j]) for j in range(cols.shape[1])], axis=1)
    sd = np.nanstd(out, axis=0)
    return out / np.where(sd > 0, sd, np.inf)


def fold_coherence(series: np.ndarray, period: float, *, bins: int = FOLD_BINS, window: float | None = None) -> float:
    """How much of ``series`` (T, k...) repeats with ``period`` frames: chance-corrected R^2 of a fold.

    Every finite sample of every column (detrended run by run, unit variance) is put in the bin
    ``floor(bins * frac(t / period))`` of its column and of its window of ``window`` frames (default
    :data:`FOLD_WINDOW_CYCLES` periods; windows let the phase drift slowly, as a real animal's
    strides vary). R^2_adj = 1 - (SS_within / (N - cells)) / (SS_total / (N - windows)), the sums of
    squares taken about the cell means and the window means: 0 for noise, 1 for a series that
    repeats exactly. NaN without enough samples.
    """
    w = FOLD_WINDOW_CYCLES * period if window is None else float(window)
    return _coherence(_standardized(_columns(series)), period, int(bins), w)


def _coherence(z: np.ndarray, period: float, bins: int, window: float) -> float:
    t, j = np.nonzero(np.isfinite(z))
    v = z[t, j]
    if v.size < 4:
        return float("nan")
    w = (t // max(window, 1.0)).astype(np.int64)
    b = np.minimum((np.mod(t / period, 1.0) * bins).astype(np.int64), bins - 1)
    nw = int(w.max()) + 1
    win = j * nw + w
    cell = win * bins + b

    def ss(key: np.ndarray, size: int) -> tuple[float, int]:
        cnt = np.bincount(key, minlength=size)
        s = np.bincount(key, weights=v, minlength=size)
        used = cnt > 0
        return float((v**2).sum() - (s[used] ** 2 / cnt[used]).sum()), int(used.sum())

    ss_w, g_cells = ss(cell, z.shape[1] * nw * bins)
    ss_t, g_win = ss(win, z.shape[1] * nw)
    n = v.size
    if n - g_cells <= 0 or not ss_t > 0:
        return float("nan")
    return float(1.0 - (ss_w / (n - g_cells)) / (ss_t / (n - g_win)))


def fold_period(
    series: np.ndarray,
    lo: float,
    hi: float,
    *,
    bins: int = FOLD_BINS,
    window_cycles: float = FOLD_WINDOW_CYCLES,
    step: float = 0.002,
    tolerance: float = 0.02,
    max_samples: int = 200_000,
) -> tuple[float, float]:
    """The period in [lo, hi] frames whose fold is most coherent (:func:`fold_coherence`), sub-frame.

    Periods on a geometric grid of relative ``step`` are scored with bins of equal width (``bins``
    per ``lo`` frames) and windows of equal length (``window_cycles`` times ``lo``), so that a fold
    at twice the period scores what the fold at the period does unless alternate cycles really
    differ. The answer is the peak of the shortest local maximum within ``tolerance`` of the best
    score, refined on a grid four times finer (its bin count held fixed; all samples, where the
    coarse grid saw only the first ``max_samples`` of a long clip) as the centre of the top of that
    peak (the scores above 70 % of its height, weighted by their excess). Returns
    ``(period, coherence at it)``; NaN when nothing scores above 0.
    """
    z = _standardized(_columns(series))
    lo = max(float(lo), 2.0)
    hi = max(float(hi), lo * (1.0 + 2 * step))
    window = window_cycles * lo

    def score_of(zz: np.ndarray, ps: np.ndarray) -> np.ndarray:
        s = np.array([_coherence(zz, p, max(2, int(round(bins * p / lo))), window) for p in ps])
        return np.where(np.isfinite(s), s, -np.inf)

    zc = z[: max(1, max_samples // max(1, z.shape[1]))]
    grid = lo * (1.0 + step) ** np.arange(int(np.ceil(np.log(hi / lo) / np.log1p(step))) + 1)
    score = score_of(zc, grid)
    if not score.max() > 0:
        return float("nan"), float("nan")
    padded = np.concatenate([[-np.inf], score, [-np.inf]])
    is_max = (padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:])
    k = int(np.nonzero(is_max & (score >= score.max() - tolerance))[0][0])
    near = np.nonzero((grid >= grid[k] / 1.25) & (grid <= grid[k] * 1.25))[0]
    k = int(near[np.argmax(score[near])])  # the top of that peak (multiples lie 2x apart)
    # Refine on the whole clip around it, bin count held fixed: the centre of the top of the peak
    # (scores within 30 % of the peak's height over the fine grid's minimum, weighted by their excess).
    nb = max(2, int(round(bins * grid[k] / lo)))
    fine = grid[k] * (1.0 + step / 4.0) ** np.arange(-40, 41)
    score = np.array([_coherence(z, p, nb, window) for p in fine])
    score = np.where(np.isfinite(score), score, -np.inf)
    k = int(np.argmax(score))
    thr = score[k] - 0.3 * (score[k] - score[np.isfinite(score)].min())
    a = b = k
    while a > 0 and score[a - 1] >= thr:
        a -= 1
    while b < len(fine) - 1 and score[b + 1] >= thr:
        b += 1
    w = score[a : b + 1] - thr
    p = float((fine[a : b + 1] * w).sum() / w.sum()) if w.sum() > 0 else float(fine[k])
    return p, _coherence(z, p, nb, window)


def _fmt_candidates(c: dict) -> str:
    return ", ".join(f"{k} {v:.2f}" for k, v in c.items() if np.isfinite(v)) or "none"


def _gain(s_short: float, s_long: float) -> float:
    """Fraction of what the fold at the shorter period leaves unexplained that the longer one explains."""
    return (s_long - s_short) / max(1.0 - s_short, 1e-9)


def _multiple_gain(z: np.ndarray, p: float, k: int) -> tuple[float, float]:
    """Coherence at ``p`` and the gain of the fold at ``k p`` over it, with bins of equal width and
    windows of equal length (:data:`FOLD_BINS` per ``p``, :data:`FOLD_WINDOW_CYCLES` times ``k p``)."""
    w = FOLD_WINDOW_CYCLES * k * p
    s1 = _coherence(z, p, FOLD_BINS, w)
    sk = _coherence(z, k * p, k * FOLD_BINS, w)
    return s1, _gain(s1, sk)


def _reconcile(cols: np.ndarray, cands: list, agreement: float) -> tuple[float, float, float]:
    """The fold period the candidates (frames) support most: ``(period, coherence, alternation)``.

    Around each candidate c (merged when within 3 %) :func:`fold_period` finds the most coherent
    period in [c / 1.2, 1.2 c]; where its half (or third) is as coherent (the fold at the found
    period gains less than :data:`MAX_ALTERNATION` over it, and it scores at least half as much) the
    found one is a multiple and is replaced by the refined half (third). The fold period with the
    most candidates within ``agreement`` wins (ties: the higher coherence). ``alternation``: the gain
    of the fold at twice the winner over the winner (large when alternate cycles differ).
    """
    z = _standardized(cols)
    distinct: list[float] = []
    for c in sorted(cands):
        if not distinct or c > distinct[-1] * 1.03:
            distinct.append(float(c))
    n = cols.shape[0]
    found = []
    for c in distinct:
        f, sc = fold_period(cols, c / 1.2, min(1.2 * c, n / 2.0))
        if not np.isfinite(f):
            continue
        for k in (2, 3):
            if f / k < 2.0:
                break
            s_sub, gain = _multiple_gain(z, f / k, k)
            if gain < MAX_ALTERNATION and s_sub >= 0.5 * sc:
                fk, sk = fold_period(cols, f / k / 1.1, f / k * 1.1)
                if np.isfinite(fk):
                    f, sc = fk, sk
                    break
        found.append((sum(abs(v - f) <= agreement * f for v in cands), sc, f))
    if not found:
        return float("nan"), float("nan"), float("nan")
    _, sc, f = max(found)
    alternation = _multiple_gain(z, f, 2)[1] if 2.0 * f < n / 2.0 else float("nan")
    return f, sc, alternation


def estimate_period(
    series: np.ndarray,
    fps: float,
    *,
    source: str = "<array>",
    prominence: float = 0.3,
    smooth: int = 3,
    agreement: float = DEFAULT_AGREEMENT,
    max_interval_cv: float = DEFAULT_MAX_INTERVAL_CV,
    min_cycles: float = MIN_CYCLES,
    min_confidence: float = MIN_CONFIDENCE,
    forward: np.ndarray | None = None,
) -> PeriodEstimate:
    """Gait period of a clip: four estimates reconciled (docs/reference.md, "Period").

    ``series`` (T, k...) are the clip's foot trajectories (frames along axis 0; NaN where a point is
    missing: every finite run counts), ``fps`` its frame rate, ``source`` names the clip in errors.
    The estimates [frames]: the paper's mean peak distance and the median peak distance
    (:func:`peak_distance_period`), the autocorrelation (:func:`autocorr_period`), and the fold
    (:func:`fold_period` around each of the others, multiples resolved, :func:`_reconcile`). The
    period is the fold's that most estimates support, when at least one lies within ``agreement`` of
    it (the mean peak distance only when its interval CV is at most ``max_interval_cv``: real strides
    vary, a larger CV means miscounted peaks); ``confidence`` is the fold coherence there.

    ``forward`` (T, F), the feet's forward positions relative to the body, adds the feet's step
    cycles (:func:`step_cycles`): where the fold's coherence is below ``min_confidence`` (an animal
    whose steps vary in length and speed) but the step cycles are clear and agree with the fold,
    the period is their median (``by_steps``).

    Raises :class:`PeriodError` (naming ``source``, the numbers, every candidate, the step cycles
    and the ``period=`` to pass: the step cycles' where they are clear) when no estimate can be made,
    when no other estimate supports the fold's, when alternate cycles differ
    (:data:`MAX_ALTERNATION`), when the confidence is below ``min_confidence`` and no clear step
    cycles agree, or when the clip holds fewer than ``min_cycles`` cycles.
    """
    cols = _columns(series)
    n = cols.shape[0]
    _check_series(cols, fps, source)
    pk = peak_distance_period(cols, prominence=prominence, smooth=smooth)
    acf = autocorr_period(cols)
    others = {"peak_mean": pk.period, "peak_median": pk.median, "autocorrelation": acf}
    finite = _finite_estimates(others, pk, n, source)
    trusted = {k: v for k, v in others.items() if np.isfinite(v) and (k != "peak_mean" or pk.interval_cv <= max_interval_cv)}
    fold, conf, alternation = _reconcile(cols, list(trusted.values()) or finite, agreement)
    steps = None if forward is None else step_cycles(forward, prominence=prominence, smooth=smooth, agreement=agreement)
    step_frames = float("nan") if steps is None else steps.period
    hint = f"candidates [frames]: {_fmt_candidates({'fold': fold, **others, 'step_cycles': step_frames})}"
    if steps is not None:
        hint += f"; {steps.describe()}"
    by_steps = bool(steps is not None and steps.clear and np.isfinite(fold) and abs(steps.period - fold) <= agreement * fold
                    and not conf >= min_confidence)
    support = _check_fold(fold, conf, alternation, trusted, finite, pk, fps, source, hint, agreement,
                          -np.inf if by_steps else min_confidence,
                          suggest=step_frames if steps is not None and steps.clear else float("nan"))
    if by_steps:
        fold = steps.period
        conf = fold_coherence(cols, fold)
        support = ("step_cycles",) + tuple(k for k, v in trusted.items() if abs(v - fold) <= agreement * fold)
    n_cycles = (n - 1) / fold
    if n_cycles < min_cycles:
        raise PeriodError(
            f"{source}: the clip holds {n_cycles:.2f} gait cycles ({n} frames, period {fold:.2f} frames "
            f"= {fold / fps:.3f} s); expected at least {min_cycles:g} cycles"
        )
    return PeriodEstimate(
        frames=fold,
        seconds=fold / fps,
        acf_frames=acf,
        fps=float(fps),
        n_cycles=n_cycles,
        interval_cv=pk.interval_cv,
        n_intervals=pk.n_intervals,
        peak_frames=pk.period,
        median_frames=pk.median,
        fold_frames=fold,
        confidence=conf,
        supported_by=support,
        step_frames=step_frames,
        by_steps=by_steps,
    )


def _check_series(cols: np.ndarray, fps: float, source: str) -> None:
    """PeriodError unless ``fps`` is positive and the series (T, k) hold no inf and a finite run of at
    least two frames."""
    if not fps > 0:
        raise PeriodError(f"{source}: fps = {fps}; expected a positive frame rate")
    if np.isinf(cols).any():
        raise PeriodError(f"{source}: foot trajectories contain inf; expected finite values or NaN for gaps")
    if not np.isfinite(cols).any(axis=0).any() or max((b - a for a, b in finite_runs(np.isfinite(cols).any(axis=1))), default=0) < 2:
        raise PeriodError(f"{source}: foot trajectories contain no finite run of frames (all NaN); expected a track")


def _finite_estimates(others: dict, pk: PeakPeriod, n: int, source: str) -> list:
    """The positive finite estimates among ``others`` (name -> frames); PeriodError when there is none."""
    finite = [v for v in others.values() if np.isfinite(v) and v > 0]
    if not finite:
        counts = [len(p) for p in pk.peaks]
        raise PeriodError(
            f"{source}: too few peaks in the foot trajectories to measure a gait period "
            f"(peaks per series {counts} over {n} frames, no autocorrelation peak); expected at least 3 cycles"
        )
    return finite


def _pass_hint(p: float, fps: float) -> str:
    """The end of a PeriodError: the ``period=`` to pass if ``p`` frames is right."""
    return f"pass period={p / fps:.4g} (seconds) if {p:.2f} frames is right"


def _check_fold(
    fold: float, conf: float, alternation: float, trusted: dict, finite: list, pk: PeakPeriod, fps: float,
    source: str, hint: str, agreement: float, min_confidence: float, suggest: float = float("nan"),
) -> tuple:
    """The trusted estimates (names) within ``agreement`` of the fold period; PeriodError when there is
    no fold period, none supports it, alternate cycles differ (:data:`MAX_ALTERNATION`) or its
    coherence ``conf`` is below ``min_confidence`` (the ``period=`` proposed then: ``suggest``, the
    feet's clear step cycles, where finite)."""
    if not np.isfinite(fold):
        best = float(np.median(finite))
        raise PeriodError(f"{source}: no period repeats the foot motion ({hint}); {_pass_hint(best, fps)}")
    support = tuple(k for k, v in trusted.items() if abs(v - fold) <= agreement * fold)
    if not support:
        raise PeriodError(
            f"{source}: the gait period estimates disagree by more than {agreement:.0%} ({hint}; peak interval "
            f"CV {pk.interval_cv:.2f}); expected a steady periodic gait; {_pass_hint(fold, fps)}"
        )
    if alternation > MAX_ALTERNATION:
        raise PeriodError(
            f"{source}: alternate cycles differ: a fold at {2 * fold:.2f} frames explains {alternation:.0%} of what "
            f"one at {fold:.2f} frames leaves unexplained ({hint}); expected a steady periodic gait; "
            f"{_pass_hint(fold, fps)}, or period={2 * fold / fps:.4g} if two of these make one cycle"
        )
    if not conf >= min_confidence:
        best = suggest if np.isfinite(suggest) else fold
        raise PeriodError(
            f"{source}: the foot motion barely repeats with a period of {fold:.2f} frames (fold coherence "
            f"{conf:.2f} < {min_confidence:g}; {hint}); expected a steady periodic gait; {_pass_hint(best, fps)}"
        )
    return support


def fill_gaps_periodic(y: np.ndarray, period_frames: float, *, bins: int | None = None) -> np.ndarray:
    """``y`` (T, ...) with its NaN gaps filled from the clip's own mean cycle (for X-11, which needs
    complete series).

    Per column: the slow level is a moving average over one period of the finite samples minus the
    cycle (linear between finite averages); the cycle is the mean of the finite samples minus the
    level in ``bins`` phase bins (default one per frame of the period, at least 8) of
    ((t / period_frames) mod 1), read circularly-linearly between bin centres; three rounds of the
    two. A missing sample is its level plus its cycle.
    Finite samples are returned unchanged; a column without finite samples stays NaN.
    """
    y = np.asarray(y, dtype=np.float64)
    flat = y.reshape(y.shape[0], -1).copy()
    T = flat.shape[0]
    nb = max(8, int(round(period_frames))) if bins is None else int(bins)
    t = np.arange(T, dtype=np.float64)
    width = max(3, int(round(period_frames)))
    u = np.mod(t / period_frames, 1.0) * nb
    for j in range(flat.shape[1]):
        ok = np.isfinite(flat[:, j])
        if ok.all() or not ok.any():
            continue
        b = np.minimum(u.astype(np.int64), nb - 1)
        centres = np.arange(nb) + 0.5
        cnt = scipy.ndimage.uniform_filter1d(ok.astype(np.float64), width, mode="nearest")
        has = cnt > 1e-9
        season = np.zeros(T)
        for _ in range(3):  # level and cycle, each from the series minus the other
            v = np.where(ok, flat[:, j] - season, 0.0)
            avg = scipy.ndimage.uniform_filter1d(v, width, mode="nearest")
            level = np.interp(t, t[has], avg[has] / cnt[has])
            n_b = np.bincount(b[ok], minlength=nb)
            s_b = np.bincount(b[ok], weights=(flat[:, j] - level)[ok], minlength=nb)
            filled = n_b > 0
            xc = np.concatenate([centres[filled] - nb, centres[filled], centres[filled] + nb])
            season = np.interp(u, xc, np.tile(s_b[filled] / n_b[filled], 3))
        flat[~ok, j] = (level + season)[~ok]
    return flat.reshape(y.shape)


def samples_per_cycle(period_frames: float, *, min_samples: int = 8) -> int:
    """The integer X-11 period ``P = max(min_samples, ceil(period_frames))`` (a cycle never loses samples)."""
    if not period_frames > 0:
        raise ValueError(f"period_frames = {period_frames}; expected > 0")
    return max(int(min_samples), int(math.ceil(period_frames - 1e-9)))


def resample_to_period(y: np.ndarray, period_frames: float, P: int) -> tuple[np.ndarray, np.ndarray]:
    """Resample ``y`` (T, ...) so that one cycle of ``period_frames`` frames spans exactly ``P`` samples.

    The new samples sit at ``t_k = k * period_frames / P`` frames, k = 0 .. K-1 with ``t_{K-1} <= T - 1``;
    values come from a not-a-knot cubic spline through the frames along axis 0.
    Returns ``(y_resampled (K, ...), t_k (K,) in frames)``.
    """
    y = np.asarray(y, dtype=np.float64)
    n = y.shape[0]
    step = period_frames / P
    k = int(math.floor((n - 1) / step + 1e-9)) + 1
    t_new = np.arange(k) * step
    spline = scipy.interpolate.CubicSpline(np.arange(n, dtype=np.float64), y, axis=0)
    return spline(t_new), t_new


def resample_from_period(y_res: np.ndarray, period_frames: float, P: int, n_frames: int) -> np.ndarray:
    """Inverse of :func:`resample_to_period`: values on frames 0 .. n_frames-1 from ``y_res`` (K, ...).

    A cubic spline through the resampled points; frames past the last resampled point (less than one
    resampled step) are extrapolated by the spline's end polynomial.
    """
    y_res = np.asarray(y_res, dtype=np.float64)
    t_res = np.arange(y_res.shape[0]) * (period_frames / P)
    spline = scipy.interpolate.CubicSpline(t_res, y_res, axis=0, extrapolate=True)
    return spline(np.arange(n_frames, dtype=np.float64))


@dataclasses.dataclass(frozen=True)
class Decomposition:
    """X-11 components of a clip's series on its original frames (each shaped like the input)."""

    trend: np.ndarray
    seasonal: np.ndarray
    irregular: np.ndarray
    adjusted: np.ndarray
    P: int
    """Samples per cycle of the resampled series X-11 ran on."""
    trend_ma: int
    """Henderson length used for the trend-cycle."""


def default_trend_ma(P: int) -> int:
    """Henderson length scaled to the period as X-11 does for its native periods: the odd number in
    {P+1, P+2} (13 for P = 12 and 5 for P = 4, X-11's monthly and quarterly choices)."""
    return P + 1 if P % 2 == 0 else P + 2


def decompose_on_frames(
    y: np.ndarray,
    period_frames: float,
    *,
    min_samples: int = 8,
    seasonal_ma: str = "s3x5",
    trend_ma: int | None = None,
    sigma_limits: tuple[float, float] = (1.5, 2.5),
    x64: bool = True,
) -> Decomposition:
    """Additive X-11 (paper eq. y = TC + S + I) of ``y`` (T, k...) along axis 0, period ``period_frames``.

    Resamples to an integer period (:func:`resample_to_period`), runs :func:`vian_jax.motion.x11.decompose`
    on every column at once (vmapped; in float64 inside a ``jax.enable_x64`` context when ``x64``),
    and maps trend, seasonal, irregular and adjusted back onto the frames
    (:func:`resample_from_period`). ``trend_ma`` defaults to :func:`default_trend_ma` (P), at most
    101 (X-11's longest Henderson filter).
    """
    import jax

    from vian_jax.motion import x11

    y = np.asarray(y, dtype=np.float64)
    n = y.shape[0]
    P = samples_per_cycle(period_frames, min_samples=min_samples)
    tma = min(default_trend_ma(P), 101) if trend_ma is None else int(trend_ma)
    y_res, _ = resample_to_period(y, period_frames, P)
    flat = y_res.reshape(y_res.shape[0], -1).T  # (k, K): X-11 runs along the last axis
    with jax.enable_x64(bool(x64)):
        dtype = np.float64 if x64 else np.float32
        out = x11.decompose(
            jax.numpy.asarray(flat, dtype=dtype),
            P,
            seasonal_ma=seasonal_ma,
            trend_ma=tma,
            sigma_limits=tuple(sigma_limits),
            start=1,
        )
        parts = {name: np.asarray(getattr(out, name), dtype=np.float64) for name in ("trend", "seasonal", "irregular", "adjusted")}

    def back(a: np.ndarray) -> np.ndarray:
        a = a.T.reshape(y_res.shape)
        return resample_from_period(a, period_frames, P, n)

    return Decomposition(P=P, trend_ma=tma, **{k: back(v) for k, v in parts.items()})


__all__ = [
    "PeriodError",
    "PeakPeriod",
    "PeriodEstimate",
    "Decomposition",
    "detrend_linear",
    "find_cycle_peaks",
    "peak_distance_period",
    "autocorrelation",
    "autocorr_period",
    "finite_runs",
    "detrend_runs",
    "fold_coherence",
    "fold_period",
    "estimate_period",
    "fill_gaps_periodic",
    "samples_per_cycle",
    "resample_to_period",
    "resample_from_period",
    "default_trend_ma",
    "decompose_on_frames",
]
