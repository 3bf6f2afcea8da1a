"""Cleaning steps for keypoint tracks, one pure function each (numpy in, numpy out).

Arrays: `xy` (T, K, 2) pixel coordinates, `likelihood` (T, K). A point is missing when either
coordinate is NaN. `load_keypoints` applies, in this order: `drop_outliers`, `apply_likelihood_cutoff`,
`mask_non_finite`, `fix_pair_swaps` (between two passes of `checks.undo_lasting_swaps`),
`glitches.find_glitches`, `interpolate_gaps`, `flip_y`.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gap:
    """A run of missing frames of one keypoint, [start, stop) in frame indices."""

    role: str
    start: int
    stop: int

    @property
    def length(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class Swap:
    """Frames [start, stop) where the labels of two keypoints (a left/right pair) were exchanged."""

    roles: tuple[str, str]
    start: int
    stop: int


@dataclass(frozen=True)
class Outlier:
    """A point whose coordinates no image holds (`drop_outliers`): its role, the file's frame number, x and y."""

    role: str
    frame: int
    x: float
    y: float

    def __str__(self) -> str:
        return f"{self.role} frame {self.frame} (x={self.x:.4g}, y={self.y:.4g})"


#: A coordinate farther from the clip's median than this many times its spread (the interquartile
#: range of that axis over every point of the clip, at least 1 px) is no position in the image.
OUTLIER_SPREAD = 50.0


def drop_outliers(xy: np.ndarray, frames: Sequence[int], roles: Sequence[str]) -> tuple[np.ndarray, tuple[Outlier, ...]]:
    """Points with an infinite coordinate, or one `OUTLIER_SPREAD` spreads from the clip's median
    (a 1e300 written by a broken export), become missing (NaN) before any arithmetic reaches them
    (it would overflow); returns (a copy, the points dropped). `frames`: the file's frame number of
    each row."""
    out = np.array(xy, dtype=np.float64, copy=True)
    bad = np.isinf(out).any(axis=-1)
    finite = np.where(np.isfinite(out), out, np.nan)
    for axis in range(out.shape[-1]):
        values = finite[..., axis]
        if not np.isfinite(values).any():
            continue
        q1, median, q3 = np.nanpercentile(values, [25, 50, 75])
        limit = OUTLIER_SPREAD * max(q3 - q1, 1.0)
        with np.errstate(over="ignore", invalid="ignore"):
            bad |= np.abs(values - median) > limit
    found = tuple(Outlier(str(roles[k]), int(frames[t]), float(xy[t, k, 0]), float(xy[t, k, 1])) for t, k in np.argwhere(bad))
    out[bad] = np.nan
    return out, found


def apply_likelihood_cutoff(xy: np.ndarray, likelihood: np.ndarray, cutoff: float) -> np.ndarray:
    """Points whose likelihood is below `cutoff` (or NaN) become missing (NaN). Returns a copy."""
    xy = np.array(xy, dtype=np.float64, copy=True)
    lik = np.asarray(likelihood, dtype=np.float64)
    bad = ~(lik >= cutoff)
    xy[bad] = np.nan
    return xy


def mask_non_finite(xy: np.ndarray) -> np.ndarray:
    """A point with any NaN/inf coordinate becomes missing in both coordinates. Returns a copy.

    Multi-animal DeepLabCut writes NaN coordinates with likelihood 1 for undetected points, so the
    likelihood alone does not mark them.
    """
    xy = np.array(xy, dtype=np.float64, copy=True)
    xy[~np.isfinite(xy).all(axis=-1)] = np.nan
    return xy


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the True runs of a 1-D bool array."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def interpolate_gaps(
    xy: np.ndarray, max_gap: int, roles: Sequence[str] | None = None
) -> tuple[np.ndarray, np.ndarray, tuple[Gap, ...]]:
    """Fill interior runs of at most `max_gap` missing frames by linear interpolation in time.

    Runs longer than `max_gap`, and runs touching the first or last frame (nothing to interpolate
    from on one side), stay NaN and are returned as `Gap`s.

    Returns (filled xy, (T, K) bool mask of the filled points, unfilled gaps).
    """
    xy = np.array(xy, dtype=np.float64, copy=True)
    T, K = xy.shape[:2]
    names = list(roles) if roles is not None else [str(k) for k in range(K)]
    filled = np.zeros((T, K), dtype=bool)
    gaps: list[Gap] = []
    for k in range(K):
        miss = ~np.isfinite(xy[:, k]).all(axis=-1)
        for a, b in _runs(miss):
            if a == 0 or b == T or (b - a) > max_gap:
                gaps.append(Gap(names[k], a, b))
                continue
            w = (np.arange(a, b) - (a - 1)) / (b - (a - 1))
            xy[a:b, k] = (1.0 - w)[:, None] * xy[a - 1, k] + w[:, None] * xy[b, k]
            filled[a:b, k] = True
    return xy, filled, tuple(gaps)


def _swap_gains(xy: np.ndarray, a: int, b: int, L: int, starts: np.ndarray, min_px: float, ratio: float) -> np.ndarray:
    """Gain (distance as labelled minus swapped) of undoing the L-frame runs at ``starts``; NaN: not a candidate."""
    lo, hi = starts - 1, starts + L
    ends = np.stack([xy[lo][:, [a, b]], xy[hi][:, [a, b]]], axis=1)  # (N, 2, 2 points, 2)
    seg = xy[starts[:, None] + np.arange(L)][:, :, [a, b]]  # (N, L, 2 points, 2)
    ok = np.isfinite(ends).all(axis=(1, 2, 3)) & np.isfinite(seg).all(axis=(1, 2, 3))
    w = (np.arange(L) + 1) / (L + 1)  # = (frame - lo) / (hi - lo)
    pred = (1.0 - w)[None, :, None, None] * ends[:, :1] + w[None, :, None, None] * ends[:, 1:]
    keep = np.linalg.norm(seg - pred, axis=-1).reshape(len(starts), -1).sum(axis=-1)
    swap = np.linalg.norm(seg[:, :, ::-1] - pred, axis=-1).reshape(len(starts), -1).sum(axis=-1)
    good = ok & (keep > min_px * L) & (swap < ratio * keep)
    return np.where(good, keep - swap, np.nan)


def fix_pair_swaps(
    xy: np.ndarray,
    pairs: Sequence[tuple[int, int]],
    min_px: float,
    max_len: int = 2,
    ratio: float = 0.5,
    roles: Sequence[str] | None = None,
) -> tuple[np.ndarray, tuple[Swap, ...]]:
    """Undo brief label swaps within left/right pairs (pose estimators confuse the two legs).

    For each pair (a, b), every run of L <= `max_len` frames [t, t+L) whose neighbours t-1 and t+L
    have both points is a candidate: the straight line between the neighbours predicts both
    points, and exchanging the run's labels must bring its total distance to the prediction below
    `ratio` times the distance as labelled, which itself must exceed `min_px` per frame. The
    candidate that gains most is undone first (ties: the shorter, then the earlier run), then the
    candidates are scored again, until none is left (so a swap next to another run is judged with
    correct neighbours). Only the candidates that touch an undone run change, so they alone are
    scored again (a heap of the rest): O(T log T) for T frames.

    Returns (xy with the swaps undone, the swaps undone, in frame order).
    """
    xy = np.array(xy, dtype=np.float64, copy=True)
    T = xy.shape[0]
    names = list(roles) if roles is not None else [str(k) for k in range(xy.shape[1])]
    found: list[Swap] = []
    lengths = range(1, max_len + 1)
    for a, b in pairs:
        done = np.zeros(T, dtype=bool)
        gain = {L: np.full(T, np.nan) for L in lengths}  # current gain of the run starting at t
        heap: list[tuple[float, int, int]] = []

        def score(L: int, starts: np.ndarray) -> None:
            starts = starts[(starts >= 1) & (starts < T - L)]
            starts = starts[[not done[t : t + L].any() for t in starts]] if done.any() else starts
            g = _swap_gains(xy, a, b, L, starts, min_px, ratio) if starts.size else np.zeros(0)
            gain[L][starts] = g
            for t in starts[np.isfinite(g)]:
                heapq.heappush(heap, (-gain[L][t], L, int(t)))

        for L in lengths:
            score(L, np.arange(1, max(T - L, 1)))
        while heap:
            neg, L, t = heapq.heappop(heap)
            hi = t + L
            if done[t:hi].any() or gain[L][t] != -neg:
                continue  # overlaps an undone run, or scored again since
            xy[t:hi, a], xy[t:hi, b] = xy[t:hi, b].copy(), xy[t:hi, a].copy()
            done[t:hi] = True
            found.append(Swap((names[a], names[b]), t, hi))
            for m in lengths:  # runs whose neighbours or frames lie in [t, hi)
                gain[m][max(t - m, 0) : hi + 1] = np.nan
                score(m, np.arange(t - m, hi + 1))
    found.sort(key=lambda s: (s.start, s.roles))
    return xy, tuple(found)


def flip_y(xy: np.ndarray, height: float) -> np.ndarray:
    """Image coordinates (y down) -> y up: y' = height - y. Its own inverse. Returns a copy."""
    xy = np.array(xy, dtype=np.float64, copy=True)
    xy[..., 1] = height - xy[..., 1]
    return xy
