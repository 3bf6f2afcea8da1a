"""The motion pattern on the robot's grid: scaled to the A1's reach (`scale_to_robot`), folded into
one cycle (`fold_cycles`) or laid out over the clip's whole cycles (`unfold_cycles`), and
differentiated (`foot_velocity`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.interpolate

from vian_jax.motion.reference.core import ReferenceBuildError

#: A1 foot reach used as X_lim (paper eq. f_i = X_lim_i / range(S_i) * S_i): stride range along x [m].
DEFAULT_STRIDE_RANGE = 0.2
#: ... and lift range along z [m].
DEFAULT_LIFT_RANGE = 0.07


def scale_to_robot(S: np.ndarray, limits: Any) -> np.ndarray:
    """Paper eq. f_i(t) = X_lim_i / Max(S_i) * S_i(t), "Max(S_i)" read as the range of S_i.

    ``S`` (T, ..., A): patterns over time (axis 0), e.g. (T, 4, 2) per foot and axis; ``limits``
    broadcasts to ``S.shape[1:]`` (e.g. (stride, lift) per axis, or (4, 2) per foot and axis).
    The range max_t S - min_t S is taken along axis 0 for each foot and axis separately; the result
    has range ``limits`` exactly. A constant series (range 0) is an error.
    """
    S = np.asarray(S, dtype=np.float64)
    lim = np.broadcast_to(np.asarray(limits, dtype=np.float64), S.shape[1:])
    rng = S.max(axis=0) - S.min(axis=0)
    if np.any(~(rng > 0)):
        bad = np.argwhere(~(rng > 0))[0]
        raise ReferenceBuildError(f"scale_to_robot: pattern at index {tuple(bad.tolist())} has zero range; expected a moving foot")
    return lim / rng * S


def _scale_pattern(pattern: np.ndarray, stride_range: float, lift_range: float, source: str) -> np.ndarray:
    """:func:`scale_to_robot` with X_lim = (``stride_range``, ``lift_range``); its error names ``source``."""
    try:
        return scale_to_robot(pattern, (float(stride_range), float(lift_range)))
    except ReferenceBuildError as e:
        raise ReferenceBuildError(f"{source}: {e}") from None


def fold_cycles(
    y: np.ndarray, period_frames: float, n: int, *, t0: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Folds a clip's series ``y`` (T, ...) into one cycle on ``n`` phase samples (mean over cycles).

    Phase of frame t: ((t - t0) / period_frames) mod 1. Grid sample j (phase j / n) is the mean of
    the series at every time t0 + (k + j / n) * period_frames inside [0, T - 1] (all integer k),
    read from a cubic spline through the frames. Returns ``(mean (n, ...), std (n, ...) across those
    occurrences, count (n,))``.
    """
    y = np.asarray(y, dtype=np.float64)
    T = y.shape[0]
    spline = scipy.interpolate.CubicSpline(np.arange(T, dtype=np.float64), y, axis=0)
    phases = np.arange(n) / n
    k_lo = math.floor(-t0 / period_frames) - 1
    k_hi = math.ceil((T - 1 - t0) / period_frames) + 1
    ks = np.arange(k_lo, k_hi + 1)
    times = t0 + (ks[:, None] + phases[None, :]) * period_frames  # (K, n)
    valid = (times >= 0.0) & (times <= T - 1 + 1e-9)
    vals = spline(np.clip(times, 0.0, T - 1).ravel()).reshape(times.shape + y.shape[1:])
    w = valid.reshape(valid.shape + (1,) * (y.ndim - 1)).astype(np.float64)
    count = valid.sum(axis=0)
    cnt = count.reshape((n,) + (1,) * (y.ndim - 1))
    mean = (vals * w).sum(axis=0) / cnt
    var = (((vals - mean[None]) ** 2) * w).sum(axis=0) / np.maximum(cnt - 1, 1)
    return mean, np.sqrt(var), count


def whole_cycles(T: int, period_frames: float, t0: float = 0.0) -> int:
    """Number K of whole cycles of ``period_frames`` that fit in frames [t0, T - 1] of a T-frame clip."""
    return int(math.floor((T - 1 - t0) / period_frames + 1e-9))


def unfold_cycles(y: np.ndarray, period_frames: float, n: int, *, t0: float, cycles: int) -> np.ndarray:
    """The clip's series ``y`` (T, ...) on ``n`` samples per cycle over ``cycles`` whole cycles, in time order.

    Sample k n + j is y at time t0 + (k + j / n) * period_frames (cycle k, phase j / n), read from the
    same cubic spline through the frames as :func:`fold_cycles`, whose mean over k (cycles wholly
    inside the clip) is the fold. Returns (cycles * n, ...). The cycles must lie inside [0, T - 1].
    """
    y = np.asarray(y, dtype=np.float64)
    T = y.shape[0]
    if cycles < 1 or t0 < 0 or t0 + cycles * period_frames > T - 1 + 1e-6:
        raise ValueError(
            f"unfold_cycles: {cycles} cycles of {period_frames:g} frames from frame {t0:g} do not fit in "
            f"{T} frames; expected t0 >= 0 and t0 + cycles * period_frames <= {T - 1}"
        )
    spline = scipy.interpolate.CubicSpline(np.arange(T, dtype=np.float64), y, axis=0)
    times = t0 + np.arange(cycles * n, dtype=np.float64) / n * period_frames
    return spline(np.minimum(times, T - 1))


def foot_velocity(f: np.ndarray, dt: float, *, periodic: bool = True) -> np.ndarray:
    """Motion reference v_body_i = d/dt f_i(t) (paper, "Consistency Reward") by central differences.

    ``f`` (n, ...) on a grid of spacing ``dt`` [s]; periodic: the grid wraps (one gait cycle),
    else one-sided differences at both ends (``np.gradient``).
    """
    f = np.asarray(f, dtype=np.float64)
    if periodic:
        return (np.roll(f, -1, axis=0) - np.roll(f, 1, axis=0)) / (2.0 * dt)
    return np.gradient(f, dt, axis=0)
