"""Contact rules on one folded cycle: which samples a foot stands on the ground (paper, "Consistency
Reward"), by its height (the paper's gamma line) or by its speed over the ground (the default), one
swing per cycle, and the touch-down phase of each foot."""

from __future__ import annotations

import numpy as np

#: Contact threshold coefficient gamma (paper: 0.1).
DEFAULT_GAMMA = 0.1
#: Contact rules of build_reference: "speed" (foot still on the ground, default) or "height" (paper's gamma rule).
CONTACTS = ("speed", "height")
#: A foot moving over the ground at less than this fraction of the body's speed is in stance.
DEFAULT_STANCE_SPEED = 0.3


def contact_from_height(z: np.ndarray, gamma: float = DEFAULT_GAMMA) -> tuple[np.ndarray, np.ndarray]:
    """Contact reference d_i (paper, "Consistency Reward", Fig. 4) from foot heights ``z`` (T, ...).

    Threshold line per foot: h_min + gamma * (h_max - h_min), extremes along axis 0. d = 1 where the
    height is at or below the line (on the ground), else 0. Returns ``(d (T, ...) float, line (...))``.
    """
    z = np.asarray(z, dtype=np.float64)
    lo, hi = z.min(axis=0), z.max(axis=0)
    line = lo + float(gamma) * (hi - lo)
    return (z <= line).astype(np.float64), line


def stance_speed_score(x: np.ndarray) -> np.ndarray:
    """How fast each foot moves over the ground, in units of the body's speed: (n, F) from the
    forward positions ``x`` (n, F) of one folded cycle relative to the body (level frame).

    A foot on the ground moves backwards relative to the body at the body's speed V; the foot's
    speed over the ground is dx/dphase + V. V per foot: minus the median of its negative
    dx/dphase (backward motion is stance, bar the short retraction before a touch-down). Returns
    |dx/dphase + V| / V (0 in stance, about 1 / (1 - duty) and more in swing); periodic differences.
    """
    x = np.asarray(x, dtype=np.float64)
    v = (np.roll(x, -1, axis=0) - np.roll(x, 1, axis=0)) / 2.0
    back = np.where(v < 0, v, np.nan)
    V = -np.nanmedian(back, axis=0)
    V = np.where(np.isfinite(V) & (V > 0), V, np.inf)
    return np.abs(v + V) / V


def contact_from_speed(x: np.ndarray, threshold: float = DEFAULT_STANCE_SPEED) -> tuple[np.ndarray, np.ndarray]:
    """Contact d_i from forward motion: on the ground where the foot moves over the ground at less
    than ``threshold`` times the body's speed (:func:`stance_speed_score` of ``x`` (n, F) of one
    folded cycle). Returns ``(d (n, F) float, score (n, F))``.

    The forward position relative to the body needs no ground line (a panning camera cancels) and a
    rolling paw does not lift it; the stance of the mocap takes' 3D truth is defined the same way
    (:func:`vian_jax.examples.mocap.mocap_truth`, 0.3 of the pelvis's speed).
    """
    score = stance_speed_score(x)
    return (score < float(threshold)).astype(np.float64), score


def contact_rule(
    f: np.ndarray, rule: str, *, gamma: float = DEFAULT_GAMMA, stance_speed: float = DEFAULT_STANCE_SPEED
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact of one folded cycle ``f`` (n, F, 2) by ``rule`` ("speed": :func:`contact_from_speed`;
    "height": :func:`contact_from_height`), one swing per cycle (:func:`single_swing_contact`).

    Returns ``(d (n, F), signal (n, F), threshold (F,))``: the signal is above the threshold in
    swing (the speed score, or the height), for the sub-sample touch-downs of :func:`stance_onsets`.
    """
    if rule == "speed":
        d, signal = contact_from_speed(f[..., 0], stance_speed)
        thr = np.full(f.shape[1], float(stance_speed))
    elif rule == "height":
        d, thr = contact_from_height(f[..., 1], gamma)
        signal = f[..., 1]
    else:
        raise ValueError(f"contact rule {rule!r}; expected one of {CONTACTS}")
    return single_swing_contact(d, signal), signal, thr


def single_swing_contact(contact: np.ndarray, z: np.ndarray) -> np.ndarray:
    """One stance and one swing per cycle: ``contact`` (n, F) of one folded cycle with every swing
    run but the one holding the foot's highest point (``z`` (n, F)) counted as stance.

    Tracking noise on a flat stance crosses the gamma line and splits the stance
    (:func:`contact_from_height` marks a ripple above the line as swing); a foot swings once per
    cycle. A foot with no swing (or no stance) is returned unchanged.
    """
    c = np.asarray(contact, dtype=np.float64).copy()
    z = np.asarray(z, dtype=np.float64)
    n = c.shape[0]
    for i in range(c.shape[1]):
        swing = c[:, i] < 0.5
        if swing.all() or not swing.any():
            continue
        top = int(np.argmax(np.where(swing, z[:, i], -np.inf)))
        keep = np.zeros(n, dtype=bool)
        k = top
        while swing[k % n] and not keep[k % n]:
            keep[k % n] = True
            k += 1
        k = top - 1
        while swing[k % n] and not keep[k % n]:
            keep[k % n] = True
            k -= 1
        c[:, i] = np.where(keep, 0.0, 1.0)
    return c


def stance_runs(contact: np.ndarray) -> np.ndarray:
    """(F,) number of stance runs per foot in one folded cycle ``contact`` (n, F) (wrapping)."""
    c = np.asarray(contact) > 0.5
    starts = c & ~np.roll(c, 1, axis=0)
    return np.where(c.all(axis=0), 1, starts.sum(axis=0))


def contact_from_stance(duty: np.ndarray, touchdown: np.ndarray, n: int) -> np.ndarray:
    """(n, F) contact of one cycle on ``n`` phase samples: foot i on the ground from phase
    ``touchdown[i]`` for ``duty[i]`` of the cycle (wrapping); sample j (phase j / n) is in stance
    when its phase lies in [touchdown, touchdown + duty)."""
    ph = np.arange(n, dtype=np.float64)[:, None] / n
    rel = np.mod(ph - np.asarray(touchdown, dtype=np.float64)[None, :] + 1e-9, 1.0)
    return (rel < np.asarray(duty, dtype=np.float64)[None, :]).astype(np.float64)


def stance_onsets(contact: np.ndarray, z: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Touch-down phase of each foot on a periodic grid: (4,) in [0, 1).

    ``contact`` (n, F) and heights ``z`` (n, F) of one cycle, ``line`` (F,) the contact threshold.
    The touch-down is the start of the longest stance run (wrapping), refined to the sub-sample
    point where the height crosses the threshold line downwards (linear between grid samples).
    NaN for a foot that is always or never in contact.
    """
    contact = np.asarray(contact) > 0.5
    n, F = contact.shape
    out = np.full((F,), np.nan)
    for i in range(F):
        c = contact[:, i]
        if c.all() or not c.any():
            continue
        starts = np.nonzero(c & ~np.roll(c, 1))[0]
        lengths = []
        for s in starts:
            L = 0
            while L < n and c[(s + L) % n]:
                L += 1
            lengths.append(L)
        s = int(starts[int(np.argmax(lengths))])
        z0, z1 = z[(s - 1) % n, i], z[s, i]
        frac = (z0 - line[i]) / (z0 - z1) if z0 != z1 else 1.0
        out[i] = ((s - 1 + float(np.clip(frac, 0.0, 1.0))) / n) % 1.0
    return out
