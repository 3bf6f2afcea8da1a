"""Stance timing on the clip's frames: each foot's speed over the ground frame by frame, its
touch-downs and lift-offs (`stance_times`), the duty factors and touch-down phases they give, and
the contact they give at any time of the clip."""

from __future__ import annotations

from typing import Any

import numpy as np

from vian_jax.motion.reference.contact import DEFAULT_STANCE_SPEED
from vian_jax.motion.reference.core import StanceTimes

#: Window of the per-frame foot speed (:func:`foot_speed_frames`): a quadratic fitted over this
#: fraction of a gait cycle, at least 5 frames [cycles].
STANCE_SMOOTH = 0.15


def foot_speed_frames(x: np.ndarray, period_frames: float, smooth: float = STANCE_SMOOTH) -> np.ndarray:
    """(T, F) forward velocity of each foot relative to the body [px / frame] from its forward
    positions ``x`` (T, F) on the clip's frames (NaN where unseen): the slope of a quadratic fitted
    over ``smooth`` cycles (Savitzky-Golay, odd window of at least 5 frames), on every finite run of
    at least that many frames; NaN elsewhere."""
    import scipy.signal

    from vian_jax.motion.period import finite_runs

    x = np.asarray(x, dtype=np.float64)
    w = max(5, 2 * int(round(float(smooth) * period_frames / 2.0)) + 1)
    v = np.full(x.shape, np.nan)
    for i in range(x.shape[1]):
        for a, b in finite_runs(np.isfinite(x[:, i]), w):
            v[a:b, i] = scipy.signal.savgol_filter(x[a:b, i], w, 2, deriv=1, mode="interp")
    return v


def body_speed_frames(v: np.ndarray, period_frames: float, threshold: float = DEFAULT_STANCE_SPEED) -> np.ndarray:
    """(T,) the body's speed over the ground [px / frame] from the feet's velocities ``v`` (T, F)
    relative to the body (:func:`foot_speed_frames`): feet on the ground move backwards at it.

    Per block of one cycle (centres half a cycle apart): V starts at minus the median of the
    negative velocities and becomes minus the median of the velocities within ``threshold`` V of
    -V (the stance plateau; the swing's slow ends are left out), four rounds; linear between the
    block centres. A block without a backward-moving foot takes its neighbours' value.
    """
    v = np.asarray(v, dtype=np.float64)
    T = v.shape[0]
    centres = np.arange(0.0, T - 1 + 1e-9, max(period_frames / 2.0, 1.0))
    V = np.full(centres.size, np.nan)
    for k, c in enumerate(centres):
        a, b = int(max(0, round(c - period_frames / 2))), int(min(T, round(c + period_frames / 2) + 1))
        vv = v[a:b].ravel()
        vv = vv[np.isfinite(vv)]
        if not (vv < 0).any():
            continue
        s = -float(np.median(vv[vv < 0]))
        for _ in range(4):
            near = np.abs(vv + s) < threshold * s
            if not near.any():
                break
            s = -float(np.median(vv[near]))
        V[k] = s
    ok = np.isfinite(V) & (V > 0)
    if not ok.any():
        return np.full(T, np.nan)
    return np.interp(np.arange(T, dtype=np.float64), centres[ok], V[ok])


def ground_speed_score(
    x: np.ndarray, period_frames: float, threshold: float = DEFAULT_STANCE_SPEED, smooth: float = STANCE_SMOOTH
) -> np.ndarray:
    """(T, F) each foot's speed over the ground in units of the body's, frame by frame, from the
    forward positions ``x`` (T, F) relative to the body (NaN where unseen).

    A foot's velocity over the ground is its velocity relative to the body minus that of the other
    feet standing on the ground at the same frame (they stand still, so their relative velocity is
    minus the body's, surges and a moving camera included); where no other foot stands, minus the
    body speed V of :func:`body_speed_frames`. Standing feet: score below ``threshold``, two rounds
    (the first with V alone). Score = |v_i - mean of the other standing feet's v| / V: 0 in stance,
    about 1 / (1 - duty) and more in swing; NaN where the foot is unseen.
    """
    v = foot_speed_frames(x, period_frames, smooth)
    V = body_speed_frames(v, period_frames, threshold)[:, None]
    ground = np.repeat(-V, v.shape[1], axis=1)  # the standing feet's relative velocity
    score = np.abs(v - ground) / V
    for _ in range(2):
        stand = np.nan_to_num(score, nan=np.inf) < threshold
        for i in range(v.shape[1]):
            others = [j for j in range(v.shape[1]) if j != i]
            w = stand[:, others]
            n = w.sum(axis=1)
            mean = np.where(w, np.nan_to_num(v[:, others]), 0.0).sum(axis=1) / np.maximum(n, 1)
            ground[:, i] = np.where(n > 0, mean, -V[:, 0])
        score = np.abs(v - ground) / V
    return score


def stance_times(score: np.ndarray, period_frames: float, threshold: float = DEFAULT_STANCE_SPEED) -> StanceTimes:
    """Touch-down and lift-off of every stride of each foot from its ground-speed ``score`` (T, F)
    (:func:`ground_speed_score`), one stance per stride.

    Strides: from one swing to the next, the swings being the score's peaks above 1 (a swinging
    foot outruns the body) at least half a cycle apart (``scipy.signal.find_peaks``, prominence 0.5).
    Between two swing peaks the stance runs from the first frame below ``threshold`` to the last
    (noise that crosses the threshold inside a stance cannot split it); touch-down and lift-off
    are the sub-frame crossings, linear between frames. A stride whose crossing is unseen (NaN
    next to it) or that never drops below the threshold is left out.
    """
    import scipy.signal

    score = np.asarray(score, dtype=np.float64)
    tds, los = [], []
    for i in range(score.shape[1]):
        s = score[:, i]
        peaks, _ = scipy.signal.find_peaks(
            np.nan_to_num(s, nan=0.0), height=1.0, distance=max(1, int(0.5 * period_frames)), prominence=0.5
        )
        td, lo = [], []
        for a, b in zip(peaks[:-1], peaks[1:]):
            below = a + np.flatnonzero(s[a : b + 1] < threshold)
            if below.size == 0 or not (np.isfinite(s[below[0] - 1]) and np.isfinite(s[below[-1] + 1])):
                continue
            j = int(below[0])
            td.append(j - 1 + float(np.clip((s[j - 1] - threshold) / (s[j - 1] - s[j]), 0.0, 1.0)))
            j = int(below[-1])
            lo.append(j + float(np.clip((threshold - s[j]) / (s[j + 1] - s[j]), 0.0, 1.0)))
        tds.append(np.array(td))
        los.append(np.array(lo))
    return StanceTimes(tuple(tds), tuple(los))


def _circular_mean(phases: Any) -> float:
    """Circular mean of phases [cycles] in [0, 1); NaN for none."""
    ph = np.asarray(phases, dtype=np.float64)
    if ph.size == 0:
        return float("nan")
    return float(np.mod(np.angle(np.mean(np.exp(2j * np.pi * ph))) / (2 * np.pi), 1.0))


def stance_figures_frames(st: StanceTimes, period_frames: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Duty factor, touch-down phase after FR's and stride count per foot from :class:`StanceTimes`.

    Duty factor: mean over strides of stance / stride (touch-down to lift-off over touch-down to the
    next touch-down, successive strides only). Touch-down phase of foot i: the circular mean over
    FR's strides of (first touch-down of i at or after FR's) - FR's touch-down, over FR's stride
    (the next FR touch-down, or ``period_frames`` after the last); FR's is 0. Returns
    ``(duty (F,), phase (F,), strides (F,))``, NaN where a foot has no whole stride (duty) or no
    touch-down after one of FR's (phase).
    """
    F = len(st.touchdown)
    duty, phase, strides = np.full(F, np.nan), np.full(F, np.nan), np.zeros(F, dtype=int)
    fr = np.asarray(st.touchdown[0])
    for i in range(F):
        td, lo = np.asarray(st.touchdown[i]), np.asarray(st.liftoff[i])
        if td.size >= 2:
            step = np.diff(td)
            ok = step < 1.5 * period_frames  # successive strides (no stride missed in between)
            if ok.any():
                duty[i] = float(np.mean(((lo[:-1] - td[:-1]) / step)[ok]))
                strides[i] = int(ok.sum())
        ph = []
        for k, t0 in enumerate(fr):
            length = fr[k + 1] - t0 if k + 1 < fr.size and fr[k + 1] - t0 < 1.5 * period_frames else period_frames
            later = td[td >= t0 - 1e-9]
            if later.size and later[0] - t0 < length + 1e-9:
                ph.append(((later[0] - t0) / length) % 1.0)
        phase[i] = _circular_mean(ph) if i else (0.0 if fr.size else np.nan)
    return duty, phase, strides


def stance_in_time(st: StanceTimes, times: np.ndarray, period_frames: float, fallback: np.ndarray) -> np.ndarray:
    """(N, F) contact at clip ``times`` (N,) [frames] from the stances found frame by frame: 1 from a
    touch-down to its lift-off, 0 from there to the next touch-down (when that follows within 1.5
    cycles); elsewhere (before the first touch-down, after the last stance, across a stride left
    out) ``fallback`` (N, F), e.g. the one-cycle contact at the samples' phases."""
    times = np.asarray(times, dtype=np.float64)
    d = np.asarray(fallback, dtype=np.float64).copy()
    for i, (td, lo) in enumerate(zip(st.touchdown, st.liftoff)):
        td, lo = np.asarray(td), np.asarray(lo)
        if td.size == 0:
            continue
        k = np.searchsorted(td, times, side="right") - 1
        ok = k >= 0
        kk = np.clip(k, 0, td.size - 1)
        down = ok & (times < lo[kk])
        nxt = np.where(kk + 1 < td.size, td[np.minimum(kk + 1, td.size - 1)], np.inf)
        up = ok & ~down & (nxt - td[kk] < 1.5 * period_frames)
        d[down, i] = 1.0
        d[up, i] = 0.0
    return d
