"""Motion adaptor output: the reference arrays that drive the robot (paper, "Motion Adaptor").

`Reference` is the contract between the video side (keypoints, X-11, keyframes) and the
simulation side (environments, rewards). Its arrays are sampled on a regular grid of `n` samples
that spans one gait cycle (periodic clips, indexed by phase in [0, 1)) or the whole clip
(aperiodic clips such as a backflip, indexed by normalized time in [0, 1]).

Feet follow the robot's (the vendor's) order: FR, FL, RR, RL. Axes per foot: (forward x, height z)
in the body frame, metres, already scaled to the A1's reach (paper eq. for f_i(t)).

Building a reference (docs/reference.md has every choice with its paper equation):

* :func:`build_reference` (gaits): period (:mod:`vian_jax.motion.period`), X-11 per foot and axis
  (seasonal S), :func:`scale_to_robot`, :func:`fold_cycles`, :func:`contact_from_height`,
  :func:`foot_velocity`; ``use_x11=False`` is the paper's "RL" ablation (raw minus mean, same scaling).
* :func:`build_aperiodic_reference` (backflip): the whole clip, no folding, key frames
  (:mod:`vian_jax.motion.keyframes`).
* :func:`save_reference` / :func:`load_reference`: ``.npz`` with :data:`FORMAT_VERSION`.
* ``python -m vian_jax.reference INPUT --out ref.npz [--figures DIR]``: the command line, in
  :mod:`vian_jax.motion.reference_cli` (it draws the figures of :mod:`vian_jax.motion.plots`, which reads this module).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import flax.struct
import jax.numpy as jnp
import numpy as np
import scipy.interpolate
import scipy.ndimage

FOOT_NAMES = ("FR", "FL", "RR", "RL")
#: Bumped whenever the saved layout changes; loading another version is an error.
FORMAT_VERSION = 1


@flax.struct.dataclass
class Reference:
    """Reference motion for one clip. Arrays are JAX (or numpy) arrays; see module docstring."""

    foot: Any
    """(n, 4, 2) f_i: scaled foot trajectory (forward x zero-mean, height z >= 0 with stance at 0) [m]."""
    contact: Any
    """(n, 4) d_i: 1 where the animal's foot is on the ground (below the gamma threshold line), else 0."""
    foot_vel: Any
    """(n, 4, 2) body-frame velocity of f_i [m/s]; rewards use only its direction (|v| >= delta)."""
    beta: Any
    """(n,) body pitch angle of the animal, head over rump [rad] (positive: head up)."""
    period: Any
    """() duration of the grid: one gait cycle (periodic), K cycles (time-indexed) or the clip (aperiodic) [s]."""
    keyframes: Any
    """(k,) int sample indices of key frames (aperiodic clips); empty for gaits."""
    periodic: bool = flax.struct.field(pytree_node=False, default=True)
    """True for gaits (grid = one cycle, wraps), False for aperiodic motions (grid = clip)."""
    cycles: int = flax.struct.field(pytree_node=False, default=1)
    """Gait cycles the grid spans: 1 for a phase-indexed (folded) cycle; K for a time-indexed
    reference (:func:`time_reference`), the clip's own K cycles one after another, looped."""
    meta: tuple = flax.struct.field(pytree_node=False, default=())
    """Source metadata as sorted (key, value) string pairs: file, mapping, parameters."""

    @property
    def n(self) -> int:
        return int(self.foot.shape[0])

    @property
    def dt(self):
        """Spacing of the grid [s]."""
        return self.period / (self.n if self.periodic else max(self.n - 1, 1))


def gait_phase(ref: Reference, phase):
    """Gait phase in [0, 1) at grid position ``phase``: ``phase`` mod 1 for a one-cycle reference,
    (K ``phase``) mod 1 for a time-indexed one of K cycles (each cycle starts at FR's touch-down)."""
    return jnp.mod(phase * ref.cycles, 1.0)


def sample(ref: Reference, phase) -> dict:
    """Reference values at `phase` (periodic: wraps at 1; aperiodic: clipped to [0, 1]).

    `phase` is the position on the whole grid: for a time-indexed reference (``ref.cycles`` = K)
    it runs once over the K cycles, i.e. it is the clip time over the grid's duration ``ref.period``.

    Linear interpolation between grid samples for the continuous fields; the contact indicator is
    taken from the nearest sample so that it stays in {0, 1}. Works under jit and vmap.
    """
    n = ref.foot.shape[0]
    if ref.periodic:
        u = jnp.mod(phase, 1.0) * n
        i0 = jnp.floor(u).astype(jnp.int32) % n
        i1 = (i0 + 1) % n
        nearest = jnp.round(u).astype(jnp.int32) % n
    else:
        u = jnp.clip(phase, 0.0, 1.0) * (n - 1)
        i0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, n - 2)
        i1 = i0 + 1
        nearest = jnp.clip(jnp.round(u).astype(jnp.int32), 0, n - 1)
    w = u - jnp.floor(u) if ref.periodic else u - i0

    def lerp(a):
        a = jnp.asarray(a)
        return a[i0] * (1.0 - w) + a[i1] * w

    return {
        "foot": lerp(ref.foot),
        "foot_vel": lerp(ref.foot_vel),
        "beta": lerp(ref.beta),
        "contact": jnp.asarray(ref.contact)[nearest],
    }


def sine_reference(
    n: int = 50,
    period: float = 0.6,
    stride: float = 0.2,
    lift: float = 0.07,
    duty: float = 0.6,
    phase_offsets=(0.0, 0.5, 0.5, 0.0),
) -> Reference:
    """A hand-made trot-like reference from sine waves (for tests and as a fallback demo).

    Each foot moves backwards at constant speed during stance (fraction `duty` of the cycle) and
    forwards on a sine arc during swing; `phase_offsets` follow FR, FL, RR, RL (default: trot).
    """
    s = np.arange(n) / n
    foot = np.zeros((n, 4, 2))
    contact = np.zeros((n, 4))
    for i, off in enumerate(phase_offsets):
        p = np.mod(s - off, 1.0)
        stance = p < duty
        x = np.where(stance, 0.5 - p / duty, -0.5 + (p - duty) / (1.0 - duty)) * stride
        z = np.where(stance, 0.0, np.sin(np.pi * (p - duty) / (1.0 - duty)) * lift)
        foot[:, i, 0], foot[:, i, 1] = x, z
        contact[:, i] = stance
    dt = period / n
    foot_vel = (np.roll(foot, -1, axis=0) - np.roll(foot, 1, axis=0)) / (2 * dt)
    return Reference(
        foot=jnp.asarray(foot, jnp.float32),
        contact=jnp.asarray(contact, jnp.float32),
        foot_vel=jnp.asarray(foot_vel, jnp.float32),
        beta=jnp.zeros((n,), jnp.float32),
        period=jnp.asarray(period, jnp.float32),
        keyframes=jnp.zeros((0,), jnp.int32),
        periodic=True,
        meta=(("source", "sine_reference"),),
    )


# ----------------------------------------------------------------------------------------------
# Motion adaptor (paper, "Motion Adaptor" and "Consistency Reward")
# ----------------------------------------------------------------------------------------------

#: A1 foot reach used as X_lim (paper eq. f_i = X_lim_i / range(S_i) * S_i): stride range along x [m].
DEFAULT_STRIDE_RANGE = 0.2
#: ... and lift range along z [m].
DEFAULT_LIFT_RANGE = 0.07
#: Contact threshold coefficient gamma (paper: 0.1).
DEFAULT_GAMMA = 0.1
#: Contact rules of build_reference: "speed" (foot still on the ground, default) or "height" (paper's gamma rule).
CONTACTS = ("speed", "height")
#: A foot moving over the ground at less than this fraction of the body's speed is in stance.
DEFAULT_STANCE_SPEED = 0.3
#: Speed threshold delta of the motion reward [m/s]: about a fifth of a typical stance foot speed.
DEFAULT_DELTA = 0.1
#: Samples of the folded gait cycle.
DEFAULT_GRID = 100
#: X-11 seasonal filter.
DEFAULT_SEASONAL_MA = "s3x5"
#: X-11 extreme-value limits (X-13's default).
DEFAULT_SIGMA_LIMITS = (1.5, 2.5)
#: Gaussian smoothing of the raw foot series of aperiodic clips (no X-11 there) [s, std].
DEFAULT_APERIODIC_SMOOTH_S = 0.05


class ReferenceFileError(ValueError):
    """A reference file that cannot be read: the message names the file, the field and what was expected."""


class ReferenceBuildError(ValueError):
    """A clip that cannot be turned into a reference: the message names the file and the problem."""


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


@dataclasses.dataclass(frozen=True)
class StanceTimes:
    """Touch-downs and lift-offs of each foot on the clip's frames (see :func:`stance_times`)."""

    touchdown: tuple
    """Per foot (FR, FL, RR, RL) an array of touch-down times [frames, sub-frame]."""
    liftoff: tuple
    """Per foot an array of the lift-off time that ends each of those stances [frames]."""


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


def contact_from_stance(duty: np.ndarray, touchdown: np.ndarray, n: int) -> np.ndarray:
    """(n, F) contact of one cycle on ``n`` phase samples: foot i on the ground from phase
    ``touchdown[i]`` for ``duty[i]`` of the cycle (wrapping); sample j (phase j / n) is in stance
    when its phase lies in [touchdown, touchdown + duty)."""
    ph = np.arange(n, dtype=np.float64)[:, None] / n
    rel = np.mod(ph - np.asarray(touchdown, dtype=np.float64)[None, :] + 1e-9, 1.0)
    return (rel < np.asarray(duty, dtype=np.float64)[None, :]).astype(np.float64)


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


def ground_line(z: np.ndarray, period_frames: float) -> tuple[np.ndarray, np.ndarray]:
    """Ground under the feet in the image, from the stance feet: ``(g (T,), offset (F,))``.

    ``z`` (T, F) image heights of the feet (y up, NaN where missing). The lowest foot of a frame
    stands on the ground (a walk always has a foot down; a trot's short flights are bridged): per
    frame the lowest of ``z - offset``, then a morphological opening over 0.1 period (it removes the
    upward excursions of flight phases) and a Gaussian of 0.03 period. ``offset`` per foot
    (perspective puts the far-side feet's ground higher in the image) starts at the foot's 10th
    percentile and becomes the median of ``z - g`` over the foot's stance frames (heights below a
    quarter of its lift); four rounds. Heights against the ground are ``z - g[:, None] - offset``: a
    panning or tilting camera, or one that follows the animal up and down, moves ``g``, not them.
    """
    z = np.asarray(z, dtype=np.float64)
    T = z.shape[0]
    have = np.isfinite(z).any(axis=1)
    if not have.any():
        raise ReferenceBuildError("ground_line: no foot height in any frame")
    w = max(3, int(round(0.1 * period_frames)))
    sigma = max(0.5, 0.03 * period_frames)
    t = np.arange(T, dtype=np.float64)
    seen = np.isfinite(z).any(axis=0)
    off = np.where(seen, np.nanpercentile(np.where(seen, z, 0.0), 10.0, axis=0), 0.0)
    g = np.zeros(T)
    for _ in range(4):
        low = np.nanmin(z[have] - off, axis=1)
        low = np.interp(t, t[have], low)
        g = scipy.ndimage.gaussian_filter1d(scipy.ndimage.grey_opening(low, size=w, mode="nearest"), sigma, mode="nearest")
        r = z - g[:, None]
        for i in np.flatnonzero(seen):
            h = r[:, i] - off[i]
            lo, hi = np.nanpercentile(h, [5.0, 95.0])
            stance = h < lo + 0.25 * (hi - lo)
            off[i] = float(np.nanmedian(r[stance, i]))
    return g, off


def foot_velocity(f: np.ndarray, dt: float, *, periodic: bool = True) -> np.ndarray:
    """Motion reference v_body_i = d/dt f_i(t) (paper, "Consistency Reward") by central differences.

    ``f`` (n, ...) on a grid of spacing ``dt`` [s]; periodic: the grid wraps (one gait cycle),
    else one-sided differences at both ends (``np.gradient``).
    """
    f = np.asarray(f, dtype=np.float64)
    if periodic:
        return (np.roll(f, -1, axis=0) - np.roll(f, 1, axis=0)) / (2.0 * dt)
    return np.gradient(f, dt, axis=0)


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


def time_reference(ref: Reference, details: ReferenceDetails) -> Reference:
    """The time-indexed reference (``reference.index=time``): the clip's own gait cycles one after another.

    ``ref`` and ``details``: a one-cycle reference and its details from :func:`build_reference`
    (``return_details=True``). The same scaled pattern f_i(t) that the fold averages (X-11 seasonal S,
    or raw minus its mean without X-11) is sampled by :func:`unfold_cycles` at the fold's times
    (phase 0 at FR's touch-down t0, ``ref.n`` samples per cycle) over the K = :func:`whole_cycles`
    cycles inside the clip, instead of averaged over them. Then, over the K cycles, as for the fold:
    x zero-mean, heights shifted to minimum 0, contact d_i from the stances found frame by frame (:func:`stance_in_time`, speed rule) or by the one-cycle reference's rule
    (:func:`contact_from_speed`, or :func:`contact_from_height` with one threshold line per foot), velocity by :func:`foot_velocity` (periodic: the grid wraps from the
    end of cycle K to the start of cycle 1, both at FR's touch-down), beta minus its mean. The result
    has K n samples, ``cycles = K`` and ``period`` = K cycles [s]; the frames before t0 and after the
    K-th cycle (less than two cycles) are left out.
    """
    meta = dict(ref.meta)
    if not ref.periodic or ref.cycles != 1 or details.phase is None:
        raise ValueError(
            "time_reference: expected a one-cycle gait reference and its details from "
            f"build_reference(..., return_details=True), got periodic={ref.periodic}, cycles={ref.cycles}"
        )
    source = meta.get("source", details.source)
    p, t0, fps = float(meta["period_frames"]), float(meta["phase0_frame"]), float(meta["fps"])
    n = ref.n
    K = whole_cycles(details.scaled.shape[0], p, t0)
    if K < 1:
        raise ReferenceBuildError(f"{source}: no whole cycle of {p:g} frames after frame {t0:g}; expected at least one")
    f = unfold_cycles(details.scaled, p, n, t0=t0, cycles=K)
    f[..., 0] -= f[..., 0].mean(axis=0)
    f[..., 1] -= f[..., 1].min(axis=0)
    if details.stance is not None:  # the stances found frame by frame, at the samples' times
        d = stance_in_time(details.stance, t0 + np.arange(K * n) / n * p, p, np.tile(np.asarray(ref.contact), (K, 1)))
    elif meta.get("contact", "height") == "speed":  # the one-cycle reference's rule, over the K cycles
        d, _ = contact_from_speed(f[..., 0], float(meta.get("stance_speed", DEFAULT_STANCE_SPEED)))
    else:
        d, _ = contact_from_height(f[..., 1], float(meta.get("gamma", DEFAULT_GAMMA)))
    beta = unfold_cycles(details.beta, p, n, t0=t0, cycles=K)
    period_s = K * p / fps
    meta.update(index="time", cycles=str(K), time_frames=f"{t0:.6g}..{t0 + K * p:.6g}")
    return Reference(
        foot=_f32(f),
        contact=_f32(d),
        foot_vel=_f32(foot_velocity(f, period_s / (K * n), periodic=True)),
        beta=_f32(beta - beta.mean()),
        period=jnp.asarray(period_s, jnp.float32),
        keyframes=jnp.zeros((0,), jnp.int32),
        periodic=True,
        cycles=K,
        meta=_meta(meta),
    )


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


class GaitWarning(UserWarning):
    """Gait figures of a reference that contradict each other (see :func:`gait_checks`)."""


#: Touch-down by the contact and by forward position (end of the forward swing) further apart than
#: this are a contradiction [cycles]; a touch-down after the end of the forward swing may also lag it
#: by up to a quarter of the swing (the foot is drawn back before it lands, as in a canter or gallop).
MAX_TOUCHDOWN_DISAGREEMENT = 0.1
#: Left and right feet of a girdle whose touch-downs are further than this from half a cycle apart
#: are asymmetric (canter, gallop, bound); one girdle so and the other half a cycle apart fits no gait [cycles].
MAX_ASYMMETRY = 0.15
#: Left and right duty factors of a girdle further apart than this are a contradiction.
MAX_DUTY_MISMATCH = 0.15


@dataclasses.dataclass(frozen=True)
class GaitSummary:
    """Gait figures of a periodic reference (see :func:`gait_summary`)."""

    period: float
    """Cycle duration [s]."""
    duty: np.ndarray
    """(4,) fraction of the cycle each foot is in contact (FR, FL, RR, RL)."""
    touchdown: np.ndarray
    """(4,) touch-down phase of each foot in [0, 1)."""
    offsets: np.ndarray
    """(4,) touch-down phase relative to FR's, in [0, 1)."""
    order: tuple
    """Feet in footfall order, starting at FR."""
    warnings: tuple = ()
    """Contradictions between the figures (:func:`gait_checks`), one sentence each."""

    def __str__(self) -> str:
        duty = ", ".join(f"{n} {d:.2f}" for n, d in zip(FOOT_NAMES, self.duty))
        off = ", ".join(f"{n} {o:.2f}" for n, o in zip(FOOT_NAMES, self.offsets))
        text = (
            f"period {self.period:.3f} s; duty factor {duty}; touch-down phase (rel. FR) {off}; "
            f"footfall order {' -> '.join(self.order)}"
        )
        return text + "".join(f"; warning: {w}" for w in self.warnings)


def _circ(a: Any, b: Any) -> np.ndarray:
    d = np.mod(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), 1.0)
    return np.minimum(d, 1.0 - d)


def forward_touchdowns(x: np.ndarray) -> np.ndarray:
    """(F,) touch-down phase by forward position: where each foot's forward x (n, F) of one cycle,
    relative to the body, is largest (the end of the swing), sub-sample by a parabola."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    k = np.argmax(x, axis=0)
    a, b, c = x[(k - 1) % n, np.arange(x.shape[1])], x[k, np.arange(x.shape[1])], x[(k + 1) % n, np.arange(x.shape[1])]
    den = a - 2.0 * b + c
    shift = np.where(den < 0, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
    return np.mod((k + np.clip(shift, -0.5, 0.5)) / n, 1.0)


def gait_checks(ref: Reference, summary: GaitSummary) -> tuple:
    """Contradictions between the gait figures of a one-cycle reference, one sentence each.

    - a foot's touch-down by its contact and by forward position (the end of its forward swing,
      :func:`forward_touchdowns`) more than :data:`MAX_TOUCHDOWN_DISAGREEMENT` apart, or, when the
      touch-down follows the end of the forward swing, more than a quarter of the swing (1 - duty) / 4
      after it (a foot drawn back before it lands);
    - one girdle's left and right touch-downs half a cycle apart (a walk, trot or pace) and the other
      girdle's not (more than :data:`MAX_ASYMMETRY` from half a cycle): no gait has both; both
      asymmetric is a canter, gallop or bound, and not warned about;
    - left and right duty factors of a girdle more than :data:`MAX_DUTY_MISMATCH` apart.
    """
    out = []
    foot = np.asarray(ref.foot, dtype=np.float64)
    td_x = forward_touchdowns(foot[..., 0])
    for i, name in enumerate(FOOT_NAMES):
        if not np.isfinite(summary.touchdown[i]):
            continue
        lag = float(np.mod(summary.touchdown[i] - td_x[i] + 0.5, 1.0) - 0.5)  # > 0: after the forward swing
        allowed = max(MAX_TOUCHDOWN_DISAGREEMENT, (1.0 - float(summary.duty[i])) / 4.0) if lag > 0 else MAX_TOUCHDOWN_DISAGREEMENT
        if abs(lag) > allowed:
            out.append(
                f"{name} touches down at phase {np.mod(summary.touchdown[i] - summary.touchdown[0], 1.0):.2f} "
                f"(rel. FR) by its contact but ends its forward swing at {np.mod(td_x[i] - summary.touchdown[0], 1.0):.2f}; "
                "the contact or the footfall order is not to be trusted"
            )
    gaps = {}
    for a, b, girdle in ((1, 0, "fore"), (3, 2, "hind")):
        gaps[girdle] = (a, b, np.mod(summary.touchdown[a] - summary.touchdown[b], 1.0))
        if abs(summary.duty[a] - summary.duty[b]) > MAX_DUTY_MISMATCH:
            out.append(
                f"the {girdle} duty factors differ ({FOOT_NAMES[b]} {summary.duty[b]:.2f}, {FOOT_NAMES[a]} "
                f"{summary.duty[a]:.2f}) by more than {MAX_DUTY_MISMATCH:g}"
            )
    odd = {g: bool(np.isfinite(v[2]) and abs(v[2] - 0.5) > MAX_ASYMMETRY) for g, v in gaps.items()}
    if odd["fore"] != odd["hind"]:
        girdle, other = ("fore", "hind") if odd["fore"] else ("hind", "fore")
        a, b, gap = gaps[girdle]
        out.append(
            f"the {girdle} feet touch down {gap:.2f} cycle apart ({FOOT_NAMES[b]} {summary.offsets[b]:.2f}, "
            f"{FOOT_NAMES[a]} {summary.offsets[a]:.2f}), not half a cycle as the {other} feet and as in a walk, trot or pace"
        )
    return tuple(out)


def fold_time_reference(ref: Reference) -> Reference:
    """The one-cycle view of a time-indexed reference of K cycles: foot, velocity and beta averaged
    over the K cycles at each phase, contact where the foot stands in at least half of them. A
    one-cycle reference is returned as it is."""
    K = int(ref.cycles)
    if K == 1:
        return ref
    n = ref.n // K

    def mean(a):
        a = np.asarray(a, dtype=np.float64)
        return a.reshape((K, n) + a.shape[1:]).mean(axis=0)

    return dataclasses.replace(
        ref, foot=mean(ref.foot), foot_vel=mean(ref.foot_vel), beta=mean(ref.beta),
        contact=(mean(ref.contact) >= 0.5).astype(np.float64), period=float(ref.period) / K, cycles=1,
    )


def _all_onsets(contact: np.ndarray, signal: np.ndarray, thr: np.ndarray) -> list:
    """Per foot the sub-sample start of every stance run of ``contact`` (N, F) (wrapping), where
    ``signal`` (N, F) crosses ``thr`` (F,) downwards, linear between samples [samples]."""
    c = np.asarray(contact) > 0.5
    N, F = c.shape
    out = []
    for i in range(F):
        starts = np.flatnonzero(c[:, i] & ~np.roll(c[:, i], 1))
        z0, z1 = signal[(starts - 1) % N, i], signal[starts, i]
        frac = np.where(z0 != z1, (z0 - thr[i]) / np.where(z0 != z1, z0 - z1, 1.0), 1.0)
        out.append(starts - 1 + np.clip(frac, 0.0, 1.0))
    return out


def _floats(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split(",")], dtype=np.float64)


def gait_summary(ref: Reference) -> GaitSummary:
    """Duty factor, touch-down phases, footfall order and their contradictions (:func:`gait_checks`)
    of a periodic reference: one cycle, or K cycles in time (:func:`time_reference`; period: one cycle).

    References built with the speed rule carry the figures measured on the clip's frames
    (``meta`` ``stance_duty`` / ``stance_touchdown``, :func:`stance_figures_frames`): those are
    given. Otherwise from the contact array: one cycle, the stance's sub-sample start
    (:func:`stance_onsets`); K cycles, every stance start of the K cycles (sub-sample), their
    circular mean phase, and the stance fraction over the K cycles. The contradictions are checked
    on the one-cycle view (:func:`fold_time_reference`).
    """
    if not ref.periodic:
        raise ValueError("gait_summary: the reference is aperiodic (a whole clip, not a gait cycle)")
    meta = dict(ref.meta)
    K = int(ref.cycles)
    one = fold_time_reference(ref)
    rule = meta.get("contact", "height")
    gamma = float(meta.get("gamma", DEFAULT_GAMMA))
    stance_speed = float(meta.get("stance_speed", DEFAULT_STANCE_SPEED))
    if "stance_duty" in meta and "stance_touchdown" in meta:
        duty, td = _floats(meta["stance_duty"]), _floats(meta["stance_touchdown"])
    elif K == 1:
        foot = np.asarray(ref.foot, dtype=np.float64)
        contact = np.asarray(ref.contact, dtype=np.float64)
        _, signal, thr = contact_rule(foot, rule, gamma=gamma, stance_speed=stance_speed)
        td = stance_onsets(contact, signal, thr)
        duty = contact.mean(axis=0)
    else:
        foot = np.asarray(ref.foot, dtype=np.float64)
        contact = np.asarray(ref.contact, dtype=np.float64)
        n = ref.n // K
        if rule == "speed":
            signal, thr = stance_speed_score(foot[..., 0]), np.full(foot.shape[1], stance_speed)
        else:
            _, thr = contact_from_height(foot[..., 1], gamma)
            signal = foot[..., 1]
        td = np.array([_circular_mean(np.mod(o / n, 1.0)) for o in _all_onsets(contact, signal, thr)])
        duty = contact.mean(axis=0)
    off = np.mod(td - td[0], 1.0)
    off = np.where(off > 1.0 - 1e-9, 0.0, off)
    g = GaitSummary(float(ref.period) / K, duty, td, off, footfall_order(off))
    return dataclasses.replace(g, warnings=gait_checks(one, g))


def footfall_order(offsets: np.ndarray, *, together: float = 0.06) -> tuple:
    """Feet in order of touch-down from ``offsets`` (4,) (phase after FR's, in [0, 1)), starting at FR.

    Feet whose touch-downs lie within ``together`` cycles of each other (circularly) form one beat
    written "FR+RL" (a trot's diagonal pairs). A NaN offset (no touch-down) comes last as "FL?".
    """
    off = np.asarray(offsets, dtype=np.float64)
    ok = [i for i in np.argsort(np.where(np.isnan(off), 2.0, off), kind="stable") if np.isfinite(off[i])]
    # Touch-downs just before FR's (offset near 1) belong to FR's beat.
    wrapped = {i: (off[i] - 1.0 if off[i] > 1.0 - together else off[i]) for i in ok}
    ok.sort(key=lambda i: (wrapped[i], i))
    beats: list[list[int]] = []
    for i in ok:
        if beats and wrapped[i] - wrapped[beats[-1][-1]] < together:
            beats[-1].append(i)
        else:
            beats.append([i])
    out = ["+".join(FOOT_NAMES[i] for i in sorted(b)) for b in beats]
    out += [FOOT_NAMES[i] + "?" for i in range(off.size) if not np.isfinite(off[i])]
    # Start at FR's beat.
    k = next((j for j, b in enumerate(out) if b.split("+")[0] == "FR" or "FR" in b.split("+")), 0)
    return tuple(out[k:] + out[:k])


@dataclasses.dataclass(frozen=True)
class ReferenceDetails:
    """The time series behind a reference, on the clip's frames (for figures and checks).

    Shapes: T frames, 4 feet (FR, FL, RR, RL), 2 axes (forward x, height z). Pixel series are in
    the body frame of :func:`vian_jax.motion.keypoints.body_frame`.
    """

    t: np.ndarray
    """(T,) time of each frame [s]."""
    raw: np.ndarray
    """(T, 4, 2) body-frame feet as read [px]."""
    pattern: np.ndarray
    """(T, 4, 2) the motion pattern that was scaled: X-11 seasonal S, or raw minus its mean [px]."""
    scaled: np.ndarray
    """(T, 4, 2) f_i(t), the scaled pattern, heights shifted by the same amount as the reference [m]."""
    contact: np.ndarray
    """(T, 4) contact of each frame: the reference's d_i at the frame's phase (gaits) or d_i itself."""
    threshold: np.ndarray
    """(4,) the contact threshold line on the reference's heights [m]."""
    beta: np.ndarray
    """(T,) body angle [rad] (unwrapped)."""
    periodic: bool
    trend: np.ndarray | None = None
    """(T, 4, 2) X-11 trend-cycle TC [px] (None without X-11)."""
    seasonal: np.ndarray | None = None
    """(T, 4, 2) X-11 seasonal S [px] (None without X-11)."""
    irregular: np.ndarray | None = None
    """(T, 4, 2) X-11 irregular I [px] (None without X-11)."""
    phase: np.ndarray | None = None
    """(T,) gait phase of each frame in [0, 1) (gaits)."""
    cycle_std: np.ndarray | None = None
    """(n, 4, 2) std across cycles of the scaled pattern at each grid phase [m] (gaits)."""
    period: Any = None
    """The :class:`vian_jax.motion.period.PeriodEstimate` (gaits)."""
    theta_mean: np.ndarray | None = None
    """(T,) mean joint angle used for key frames [rad] (aperiodic)."""
    keyframe_frames: np.ndarray | None = None
    """(k,) key frames as frame indices of the clip (aperiodic)."""
    world_height: np.ndarray | None = None
    """(T, 4) foot heights in the image, y up [px] (aperiodic: the contact is taken on these)."""
    source: str = ""
    stance: StanceTimes | None = None
    """Touch-downs and lift-offs on the clip's frames, the speed rule's contact (gaits; None for the height rule)."""


def _as_track(track_or_keypoints: Any) -> tuple[Any, str, str]:
    """(BodyTrack, source, mapping description) from a BodyTrack or Keypoints."""
    from vian_jax.motion.keypoints import body_frame, BodyTrack, Keypoints

    if isinstance(track_or_keypoints, Keypoints):
        kp = track_or_keypoints
        mapping = kp.mapping_name + ": " + ", ".join(f"{r}={kp.mapping[r]}" for r in kp.mapping)
        mapping += "".join(f", {r}=inferred" for r in kp.inferred)
        mapping += f"; frames {kp.first_frame}..{kp.first_frame + kp.n_frames - 1} ({kp.frames_how})"
        return body_frame(kp), kp.source, mapping
    if isinstance(track_or_keypoints, BodyTrack):
        tr = track_or_keypoints
        return tr, tr.source, "unknown (a BodyTrack was given)"
    raise TypeError(
        f"expected vian_jax.motion.keypoints.Keypoints or BodyTrack, got {type(track_or_keypoints).__name__}"
    )


def _longest_span(
    track: Any, ok: np.ndarray, source: str, needed: str, missing: str, span: str
) -> tuple[Any, tuple[int, int]]:
    """`track` cut to the longest run of frames where `ok` holds (warns when frames are cut).

    The messages name what the frames must show (`needed`), what is missing (`missing`) and the
    span kept (`span`).
    """
    T = ok.size
    if ok.all():
        return track, (0, T)
    from vian_jax.motion.keypoints.core import longest_true_run

    a, b = longest_true_run(ok)
    if b - a < 2:
        raise ReferenceBuildError(f"{source}: no two consecutive frames with {needed} present")
    warnings.warn(
        f"{source}: {missing} in {int((~ok).sum())} of {T} frames; using {span}, frames {a}..{b - 1}",
        stacklevel=4,
    )
    sl = slice(a, b)
    return (
        dataclasses.replace(
            track, beta=track.beta[sl], feet=track.feet[sl], t=track.t[sl] - track.t[a], origin=track.origin[sl]
        ),
        (a, b),
    )


def _finite_span(track: Any, source: str) -> tuple[Any, tuple[int, int]]:
    """The longest run of frames where beta and all feet are finite (warns when frames are cut)."""
    ok = np.isfinite(track.beta) & np.isfinite(track.feet).all(axis=(1, 2))
    return _longest_span(
        track, ok, source, "head, rump and all four feet", "keypoints missing", "the longest complete span"
    )


#: Gaps in head and rump up to this long [s] are bridged linearly for gaits (the body moves smoothly).
MAX_BODY_GAP_S = 0.5


def _bridge(y: np.ndarray, max_gap: int) -> np.ndarray:
    """``y`` (T, ...) with interior runs of at most ``max_gap`` non-finite frames filled linearly."""
    from vian_jax.motion.period import finite_runs

    y = np.array(y, dtype=np.float64, copy=True)
    T = y.shape[0]
    bad = ~np.isfinite(y.reshape(T, -1)).all(axis=1)
    for a, b in finite_runs(bad):
        if a > 0 and b < T and b - a <= max_gap:
            w = ((np.arange(a, b) - (a - 1)) / (b - (a - 1))).reshape((-1,) + (1,) * (y.ndim - 1))
            y[a:b] = (1.0 - w) * y[a - 1] + w * y[b]
    return y


def _body_span(track: Any, source: str) -> tuple[Any, tuple[int, int]]:
    """The longest run of frames where beta and the origin (head and rump) are known, after gaps
    of up to :data:`MAX_BODY_GAP_S` are bridged; feet may have gaps there (warns when frames are cut)."""
    gap = int(round(MAX_BODY_GAP_S * float(track.fps)))
    track = dataclasses.replace(track, beta=_bridge(track.beta, gap), origin=_bridge(track.origin, gap))
    ok = np.isfinite(track.beta) & np.isfinite(track.origin).all(axis=1)
    return _longest_span(track, ok, source, "head and rump", "head or rump missing", "the longest span with both")


def _meta(pairs: dict) -> tuple:
    return tuple(sorted((str(k), str(v)) for k, v in pairs.items()))


def _f32(a: Any) -> jnp.ndarray:
    return jnp.asarray(np.asarray(a, dtype=np.float32))


def build_reference(
    track_or_keypoints: Any,
    *,
    use_x11: bool = True,
    period: float | None = None,
    stride_range: float = DEFAULT_STRIDE_RANGE,
    lift_range: float = DEFAULT_LIFT_RANGE,
    gamma: float = DEFAULT_GAMMA,
    delta: float = DEFAULT_DELTA,
    grid: int = DEFAULT_GRID,
    seasonal_ma: str = DEFAULT_SEASONAL_MA,
    trend_ma: int | None = None,
    sigma_limits: tuple[float, float] = DEFAULT_SIGMA_LIMITS,
    min_samples: int = 8,
    frame: str = "level",
    ground: str = "stance",
    contact: str = "speed",
    stance_speed: float = DEFAULT_STANCE_SPEED,
    return_details: bool = False,
) -> Reference | tuple[Reference, ReferenceDetails]:
    """The motion adaptor for a gait clip: keypoint track -> one-cycle :class:`Reference`.

    Steps (docs/reference.md): the frames where head and rump are seen (feet may have gaps); the
    gait period (:func:`vian_jax.motion.period.estimate_period`: the paper's mean peak distance reconciled
    with the median peak distance, the autocorrelation and the fold, over every finite run; or
    ``period`` in seconds if given); with ``ground="stance"`` (level frame) heights against the
    ground line of the stance feet (:func:`ground_line`), with ``"image"`` the image row; gaps
    filled from the mean cycle (:func:`vian_jax.motion.period.fill_gaps_periodic`, with a warning);
    per foot and axis the motion pattern S: the X-11 seasonal component (``use_x11``; resampled to
    an integer period, float64) or, for the paper's "RL" ablation, the raw series minus its mean;
    :func:`scale_to_robot` with X_lim = (``stride_range``, ``lift_range``) [m]; :func:`fold_cycles`
    (mean over cycles) onto ``grid`` phase samples, phase 0 at FR's touch-down; x made zero-mean and
    heights shifted so that their minimum (stance) is 0; contact (``contact``) by
    :func:`contact_from_speed` (``stance_speed``, default) or the paper's :func:`contact_from_height`
    (``gamma``), with one swing per cycle (:func:`single_swing_contact`); body-frame foot velocity by :func:`foot_velocity` (periodic); beta folded likewise,
    minus its mean. ``delta`` [m/s] is the motion reward's speed threshold, recorded in ``meta``.
    Contradictions between duty factors, touch-downs and footfall order (:func:`gait_checks`) are
    warned about (:class:`GaitWarning`).

    Args:
        track_or_keypoints: a :class:`vian_jax.motion.keypoints.Keypoints` or its ``BodyTrack``.
        trend_ma: Henderson length for X-11's trend; default :func:`vian_jax.motion.period.default_trend_ma`.
        return_details: also return the :class:`ReferenceDetails` (time series for the figures).

    Raises:
        vian_jax.motion.period.PeriodError: the clip's period cannot be trusted (names the file and numbers).
        ReferenceBuildError: the clip cannot be used (names the file and the problem).
    """
    track, source, mapping = _as_track(track_or_keypoints)
    track, span = _body_span(track, source)
    fps = float(track.fps)
    raw = gait_series(track, frame)
    _check_gait_options(source, grid, ground, contact)
    est = _gait_period(raw, fps, period, source)
    p = est.frames
    raw, ground_on = _ground_heights(raw, p, frame, ground)
    stance = _clip_stance(raw, p, contact, stance_speed)
    raw, missing = _fill_feet(raw, p, source)
    pattern, decomposition = _motion_pattern(raw, p, use_x11, min_samples, seasonal_ma, trend_ma, sigma_limits)
    scaled = _scale_pattern(pattern, stride_range, lift_range, source)
    fold = _fold_pattern(scaled, p, grid, 0.0, contact, gamma, stance_speed)
    t0 = _phase_zero(fold, p, stance)
    fold = _fold_pattern(scaled, p, grid, t0, contact, gamma, stance_speed)
    d, stance_meta = (fold.d, {}) if stance is None else _stance_contact(stance, p, fold.d, fold.signal, fold.thr)
    beta_f = _fold_beta(track.beta, p, grid, t0)
    period_s = p / fps
    vel = foot_velocity(fold.f, period_s / grid, periodic=True)
    meta = _gait_meta(
        source=source, mapping=mapping, frame=frame, span=span, fps=fps, est=est, period_given=period is not None,
        ground_on=ground_on, missing=missing, t0=t0, use_x11=use_x11, decomposition=decomposition,
        stride_range=stride_range, lift_range=lift_range, gamma=gamma, contact=contact, stance_speed=stance_speed,
        delta=delta, grid=grid, seasonal_ma=seasonal_ma, sigma_limits=sigma_limits, stance_meta=stance_meta,
    )
    ref = _reference(fold.f, d, vel, beta_f, period_s, np.zeros((0,), np.int32), True, meta)
    _warn_gait(ref, source)
    if not return_details:
        return ref
    return ref, _gait_details(track, raw, pattern, scaled, fold, d, t0, est, decomposition, stance, grid, source)


def _check_gait_options(source: str, grid: int, ground: str, contact: str) -> None:
    """Raise when ``grid``, ``ground`` or ``contact`` is not one :func:`build_reference` knows."""
    if grid < 4:
        raise ReferenceBuildError(f"{source}: grid = {grid}; expected at least 4 samples per cycle")
    if ground not in GROUNDS:
        raise ValueError(f"ground = {ground!r}; expected one of {GROUNDS}")
    if contact not in CONTACTS:
        raise ValueError(f"contact = {contact!r}; expected one of {CONTACTS}")


def _gait_period(raw: np.ndarray, fps: float, period: float | None, source: str) -> Any:
    """The clip's :class:`vian_jax.motion.period.PeriodEstimate`: estimated from ``raw``, or ``period`` [s] checked."""
    from vian_jax.motion import period as period_lib

    T = raw.shape[0]
    if period is None:
        return period_lib.estimate_period(raw.reshape(T, -1), fps, source=source)
    frames = float(period) * fps
    if not frames > 0 or (T - 1) / frames < period_lib.MIN_CYCLES:
        raise period_lib.PeriodError(
            f"{source}: period {period} s = {frames:.2f} frames gives {(T - 1) / max(frames, 1e-9):.2f} "
            f"cycles in {T} frames; expected a positive period and at least {period_lib.MIN_CYCLES:g} cycles"
        )
    return period_lib.PeriodEstimate(
        frames, float(period), float("nan"), fps, (T - 1) / frames, float("nan"), 0, given=True
    )


def _ground_heights(raw: np.ndarray, p: float, frame: str, ground: str) -> tuple[np.ndarray, str]:
    """``raw`` with heights on the stance feet's ground line (level, "stance"; in place), and what they are on."""
    ground_on = ground if frame == "level" else "body frame"
    if ground_on == "stance":
        g, off = ground_line(raw[..., 1], p)
        raw[..., 1] -= g[:, None] + off
    return raw, ground_on


def _clip_stance(raw: np.ndarray, p: float, contact: str, stance_speed: float) -> StanceTimes | None:
    """The speed rule's touch-downs and lift-offs on the clip's frames, before gap filling (None: height rule)."""
    if contact != "speed":
        return None
    return stance_times(ground_speed_score(raw[..., 0], p, stance_speed), p, stance_speed)


def _fill_feet(raw: np.ndarray, p: float, source: str) -> tuple[np.ndarray, np.ndarray]:
    """``raw`` with missing foot samples filled from the clip's mean cycle (warns), and the mask of those samples."""
    from vian_jax.motion import period as period_lib

    missing = ~np.isfinite(raw)
    if missing.any():
        per_foot = ", ".join(f"{n} {m:.0%}" for n, m in zip(FOOT_NAMES, missing.any(axis=2).mean(axis=0)))
        warnings.warn(
            f"{source}: feet missing in {missing.any(axis=2).mean():.0%} of the foot samples ({per_foot}); "
            "filled from the clip's mean cycle for X-11",
            stacklevel=3,
        )
        raw = period_lib.fill_gaps_periodic(raw, p)
    return raw, missing


def _motion_pattern(
    raw: np.ndarray,
    p: float,
    use_x11: bool,
    min_samples: int,
    seasonal_ma: str,
    trend_ma: int | None,
    sigma_limits: tuple[float, float],
) -> tuple[np.ndarray, Any]:
    """The pattern S and the X-11 decomposition: its seasonal component (``use_x11``), else raw minus its mean, None."""
    from vian_jax.motion import period as period_lib

    if not use_x11:
        return raw - raw.mean(axis=0), None
    decomposition = period_lib.decompose_on_frames(
        raw, p, min_samples=min_samples, seasonal_ma=seasonal_ma, trend_ma=trend_ma, sigma_limits=sigma_limits
    )
    return decomposition.seasonal, decomposition


def _scale_pattern(pattern: np.ndarray, stride_range: float, lift_range: float, source: str) -> np.ndarray:
    """:func:`scale_to_robot` with X_lim = (``stride_range``, ``lift_range``); its error names ``source``."""
    try:
        return scale_to_robot(pattern, (float(stride_range), float(lift_range)))
    except ReferenceBuildError as e:
        raise ReferenceBuildError(f"{source}: {e}") from None


class _Fold(NamedTuple):
    """One cycle folded from the scaled pattern, with its contact."""

    f: np.ndarray
    """(n, 4, 2) mean cycle, x zero-mean, heights with minimum 0 [m]."""
    std: np.ndarray
    """(n, 4, 2) std across cycles [m]."""
    shift: np.ndarray
    """(4,) what the heights were shifted down by [m]."""
    d: np.ndarray
    """(n, 4) contact by the chosen rule."""
    line: np.ndarray
    """(4,) the height rule's threshold line [m]."""
    signal: np.ndarray
    """(n, 4) the signal the chosen rule thresholds."""
    thr: np.ndarray
    """(4,) the chosen rule's threshold."""


def _fold_pattern(
    scaled: np.ndarray, p: float, grid: int, t0: float, contact: str, gamma: float, stance_speed: float
) -> _Fold:
    """``scaled`` folded onto ``grid`` phases from frame ``t0`` (x zero-mean, heights from 0) and its contact."""
    f, std, _ = fold_cycles(scaled, p, grid, t0=t0)
    f = f.copy()
    f[..., 0] -= f[..., 0].mean(axis=0)
    shift = f[..., 1].min(axis=0)
    f[..., 1] -= shift
    _, line = contact_from_height(f[..., 1], gamma)
    d, signal, thr = contact_rule(f, contact, gamma=gamma, stance_speed=stance_speed)
    return _Fold(f, std, shift, d, line, signal, thr)


def _phase_zero(fold: _Fold, p: float, stance: StanceTimes | None) -> float:
    """The frame of phase 0: FR's mean touch-down on the clip (speed rule), else its touch-down in the phase-0 fold."""
    td = stance_onsets(fold.d, fold.signal, fold.thr)[0]
    t0 = float(td * p) if np.isfinite(td) else 0.0
    if stance is not None and stance.touchdown[0].size:
        t0 = p * _circular_mean(np.mod(stance.touchdown[0] / p, 1.0))
    return t0


def _fold_beta(beta: Any, p: float, grid: int, t0: float) -> np.ndarray:
    """The body angle folded like the feet, minus its mean [rad]."""
    beta_f, _, _ = fold_cycles(np.asarray(beta, dtype=np.float64), p, grid, t0=t0)
    return beta_f - beta_f.mean()


def _gait_meta(
    *,
    source: str,
    mapping: str,
    frame: str,
    span: tuple[int, int],
    fps: float,
    est: Any,
    period_given: bool,
    ground_on: str,
    missing: np.ndarray,
    t0: float,
    use_x11: bool,
    decomposition: Any,
    stride_range: float,
    lift_range: float,
    gamma: float,
    contact: str,
    stance_speed: float,
    delta: float,
    grid: int,
    seasonal_ma: str,
    sigma_limits: tuple[float, float],
    stance_meta: dict,
) -> dict:
    """The gait reference's ``meta``: source, period, ground, options and the stance figures."""
    p = est.frames
    tma = None if decomposition is None else decomposition.trend_ma
    return {
        "source": source,
        "mapping": mapping,
        "kind": "gait",
        "frame": frame,
        "variant": "x11" if use_x11 else "raw",
        "fps": f"{fps:g}",
        "frames": f"{span[0]}..{span[1] - 1}",
        "period_frames": f"{p:.6g}",
        "period_s": f"{p / fps:.6g}",
        "period_acf_frames": f"{est.acf_frames:.6g}",
        "period_peak_frames": f"{est.peak_frames:.6g}",
        "period_median_frames": f"{est.median_frames:.6g}",
        "period_confidence": f"{est.confidence:.3g}",
        "period_given": str(period_given),
        "ground": ground_on,
        "filled_fraction": f"{missing.any(axis=2).mean():.4g}",
        "n_cycles": f"{est.n_cycles:.4g}",
        "phase0_frame": f"{t0:.6g}",
        "stride_range": f"{stride_range:g}",
        "lift_range": f"{lift_range:g}",
        "gamma": f"{gamma:g}",
        "contact": contact,
        "stance_speed": f"{stance_speed:g}",
        "delta": f"{delta:g}",
        "grid": str(grid),
        "x11": str(bool(use_x11)),
        "x11_seasonal_ma": seasonal_ma if use_x11 else "-",
        "x11_trend_ma": str(tma) if use_x11 else "-",
        "x11_sigma_limits": f"{sigma_limits[0]:g},{sigma_limits[1]:g}" if use_x11 else "-",
        "x11_P": str(decomposition.P) if use_x11 else "-",
        "format_version": str(FORMAT_VERSION),
        **stance_meta,
    }


def _reference(
    f: np.ndarray,
    d: np.ndarray,
    vel: np.ndarray,
    beta: np.ndarray,
    period_s: float,
    keys: np.ndarray,
    periodic: bool,
    meta: dict,
) -> Reference:
    """The :class:`Reference` of these arrays (float32; key frames int32) and ``meta``."""
    return Reference(
        foot=_f32(f),
        contact=_f32(d),
        foot_vel=_f32(vel),
        beta=_f32(beta),
        period=jnp.asarray(period_s, jnp.float32),
        keyframes=jnp.asarray(np.asarray(keys, dtype=np.int32)),
        periodic=periodic,
        meta=_meta(meta),
    )


def _warn_gait(ref: Reference, source: str) -> None:
    """Warn (:class:`GaitWarning`) about each contradiction :func:`gait_summary` finds in ``ref``."""
    for w in gait_summary(ref).warnings:
        warnings.warn(f"{source}: {w}", GaitWarning, stacklevel=3)


def _gait_details(
    track: Any,
    raw: np.ndarray,
    pattern: np.ndarray,
    scaled: np.ndarray,
    fold: _Fold,
    d: np.ndarray,
    t0: float,
    est: Any,
    decomposition: Any,
    stance: StanceTimes | None,
    grid: int,
    source: str,
) -> ReferenceDetails:
    """The gait's :class:`ReferenceDetails`: the clip's series, each frame's phase and the one-cycle contact there."""
    T = raw.shape[0]
    p = est.frames
    phase = np.mod((np.arange(T) - t0) / p, 1.0)
    idx = np.round(phase * grid).astype(int) % grid
    scaled_shifted = scaled.copy()
    scaled_shifted[..., 1] -= fold.shift
    return ReferenceDetails(
        t=np.arange(T) / float(track.fps),
        raw=raw,
        pattern=pattern,
        scaled=scaled_shifted,
        contact=d[idx],
        threshold=fold.line,
        beta=np.asarray(track.beta, dtype=np.float64),
        periodic=True,
        trend=None if decomposition is None else decomposition.trend,
        seasonal=None if decomposition is None else decomposition.seasonal,
        irregular=None if decomposition is None else decomposition.irregular,
        phase=phase,
        cycle_std=fold.std,
        period=est,
        source=source,
        stance=stance,
    )


def _stance_contact(stance: StanceTimes, p: float, d: np.ndarray, signal: np.ndarray, thr: np.ndarray) -> tuple[np.ndarray, dict]:
    """The one-cycle contact (n, F) from the clip's :class:`StanceTimes` (:func:`stance_figures_frames`,
    :func:`contact_from_stance`), and its figures for ``meta``. A foot with no whole stride or no
    touch-down after one of FR's keeps the fold's contact ``d`` (its signal and threshold for the touch-down)."""
    duty, phase, strides = stance_figures_frames(stance, p)
    fold_td = stance_onsets(d, signal, thr)
    fold_td = np.mod(fold_td - (fold_td[0] if np.isfinite(fold_td[0]) else 0.0), 1.0)
    from_fold = ~(np.isfinite(duty) & np.isfinite(phase))
    duty = np.where(from_fold, d.mean(axis=0), duty)
    phase = np.where(from_fold, fold_td, phase)
    c = np.where(from_fold[None, :], d, contact_from_stance(duty, phase, d.shape[0]))
    meta = {
        "stance": "frames",
        "stance_duty": ",".join(f"{x:.6g}" for x in duty),
        "stance_touchdown": ",".join(f"{x:.6g}" for x in phase),
        "stance_strides": ",".join(str(int(k)) for k in strides),
    }
    return c, meta


def world_feet(track: Any) -> np.ndarray:
    """(T, 4, 2) feet back in the (facing-corrected) image frame, y up [px]: origin + R(beta) foot."""
    b = np.asarray(track.beta, dtype=np.float64)[:, None]
    fx, fz = track.feet[..., 0], track.feet[..., 1]
    c, s = np.cos(b), np.sin(b)
    x = fx * c - fz * s
    y = fx * s + fz * c
    return np.stack([x, y], axis=-1) + np.asarray(track.origin, dtype=np.float64)[:, None, :]


FRAMES = ("level", "body")
#: What foot heights are measured against in the level frame: the stance feet's ground line, or the image row.
GROUNDS = ("stance", "image")


def level_feet(track: Any) -> np.ndarray:
    """(T, 4, 2) feet in the level frame that moves with the body origin [px]:
    x = x_foot - x_origin (forward, facing-corrected image axis), z = y_foot (image height, y up).

    Unlike the paper's body frame (rotated by beta) its axes stay level with the ground, so a foot
    in stance has constant height whatever the head carriage (see docs/reference.md).
    """
    w = world_feet(track)
    return np.stack([w[..., 0] - np.asarray(track.origin)[:, None, 0], w[..., 1]], axis=-1)


def gait_series(track: Any, frame: str) -> np.ndarray:
    """The (T, 4, 2) per-foot (forward, height) series the gait adaptor works on: ``frame`` "level"
    (:func:`level_feet`, default) or "body" (the paper's rotated body frame, ``track.feet``)."""
    if frame == "level":
        return level_feet(track)
    if frame == "body":
        return np.asarray(track.feet, dtype=np.float64)
    raise ValueError(f"frame = {frame!r}; expected one of {FRAMES}")


def build_aperiodic_reference(
    track_or_keypoints: Any,
    *,
    stride_range: float = DEFAULT_STRIDE_RANGE,
    lift_range: float = DEFAULT_LIFT_RANGE,
    gamma: float = DEFAULT_GAMMA,
    delta: float = DEFAULT_DELTA,
    grid: int | None = None,
    smooth: float = DEFAULT_APERIODIC_SMOOTH_S,
    delta_angle: float | None = None,
    keyframe_smooth: float | None = None,
    min_spacing: float = 0.1,
    leg_root: float | None = None,
    return_details: bool = False,
) -> Reference | tuple[Reference, ReferenceDetails]:
    """The motion adaptor for an aperiodic clip (a backflip): the whole clip, no X-11, no folding.

    Feet: the body-frame series, smoothed (Gaussian, ``smooth`` seconds std; 0: none), minus their
    mean, scaled by :func:`scale_to_robot` (X_lim = stride, lift), heights shifted to minimum 0.
    Contact: :func:`contact_from_height` on each foot's height in the image (the body turns over in
    a flip, so the body-frame height says nothing about the ground). Velocity: :func:`foot_velocity`
    (not periodic). beta_ref(t): the body angle, unwrapped, minus its first frame's value.
    Key frames: :func:`vian_jax.motion.keyframes.select_keyframes` on
    :func:`vian_jax.motion.keyframes.mean_joint_angle` (``leg_root``: fraction of the body length, default
    ``keyframes.DEFAULT_ROOT``) with ``delta_angle`` [rad / frame^2] (default
    ``keyframes.DEFAULT_DELTA_ANGLE_S2 / fps^2``), ``keyframe_smooth`` [frames] (default
    ``keyframes.DEFAULT_SMOOTH_S * fps``) and ``min_spacing`` [s]. ``grid``: samples over the clip (default: one per frame);
    with another grid the arrays are linearly resampled and key frames rounded to the nearest sample.
    ``period`` is the clip's duration (T - 1) / fps.
    """
    track, source, mapping = _as_track(track_or_keypoints)
    track, span = _finite_span(track, source)
    fps = float(track.fps)
    raw = np.asarray(track.feet, dtype=np.float64)
    T = raw.shape[0]
    if T < 3:
        raise ReferenceBuildError(f"{source}: {T} frames; expected at least 3")
    sigma = float(smooth) * fps
    pattern, scaled = _aperiodic_feet(raw, sigma, stride_range, lift_range, source)
    d, world_s = _aperiodic_contact(track, sigma, gamma)
    beta = np.asarray(track.beta, dtype=np.float64)
    beta_ref = beta - beta[0]
    keys = _aperiodic_keyframes(raw, track, leg_root, delta_angle, keyframe_smooth, min_spacing)
    duration = (T - 1) / fps
    n, f, dd, bb, grid_keys = _resample_clip(scaled, d, beta_ref, keys.frames, grid, source)
    vel = foot_velocity(f, duration / (n - 1), periodic=False)
    meta = _aperiodic_meta(
        source=source, mapping=mapping, fps=fps, span=span, duration=duration, stride_range=stride_range,
        lift_range=lift_range, gamma=gamma, delta=delta, n=n, smooth=smooth, keys=keys,
    )
    ref = _reference(f, dd, vel, bb, duration, grid_keys, False, meta)
    if not return_details:
        return ref
    return ref, _aperiodic_details(track, raw, pattern, scaled, d, beta, keys, world_s, source)


def _smooth_frames(y: np.ndarray, sigma: float) -> np.ndarray:
    """``y`` smoothed along frames by a Gaussian of ``sigma`` frames std (``y`` itself for sigma <= 0)."""
    return scipy.ndimage.gaussian_filter1d(y, sigma, axis=0, mode="nearest") if sigma > 0 else y


def _aperiodic_feet(
    raw: np.ndarray, sigma: float, stride_range: float, lift_range: float, source: str
) -> tuple[np.ndarray, np.ndarray]:
    """The smoothed feet minus their mean (the pattern), and that pattern scaled to the robot, heights from 0."""
    sm = _smooth_frames(raw, sigma)
    pattern = sm - sm.mean(axis=0)
    scaled = _scale_pattern(pattern, stride_range, lift_range, source)
    scaled[..., 1] -= scaled[..., 1].min(axis=0)
    return pattern, scaled


def _aperiodic_contact(track: Any, sigma: float, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact by :func:`contact_from_height` on the smoothed foot heights in the image, and those heights [px]."""
    world_s = _smooth_frames(world_feet(track)[..., 1], sigma)
    d, _ = contact_from_height(world_s, gamma)
    return d, world_s


class _KeyFrames(NamedTuple):
    """The aperiodic clip's key frames and the settings that chose them."""

    theta: np.ndarray
    """(T,) mean joint angle [rad]."""
    frames: np.ndarray
    """(k,) key frames as frame indices of the clip."""
    root: float
    """Leg root as a fraction of the body length."""
    delta_angle: float
    """Threshold on the angle's second difference [rad / frame^2]."""
    smooth: float
    """Smoothing [frames]."""
    spacing: int
    """Least distance between key frames [frames]."""


def _aperiodic_keyframes(
    raw: np.ndarray,
    track: Any,
    leg_root: float | None,
    delta_angle: float | None,
    keyframe_smooth: float | None,
    min_spacing: float,
) -> _KeyFrames:
    """Key frames by :func:`vian_jax.motion.keyframes.select_keyframes` on the mean joint angle, defaults filled in."""
    from vian_jax.motion import keyframes as kf

    fps = float(track.fps)
    root = kf.DEFAULT_ROOT if leg_root is None else float(leg_root)
    theta = kf.mean_joint_angle(raw, track.body_length, root=root)
    d_angle = kf.DEFAULT_DELTA_ANGLE_S2 / fps**2 if delta_angle is None else float(delta_angle)
    k_smooth = kf.DEFAULT_SMOOTH_S * fps if keyframe_smooth is None else float(keyframe_smooth)
    spacing = max(1, int(round(min_spacing * fps)))
    frames = kf.select_keyframes(theta, delta_angle=d_angle, smooth=k_smooth, min_spacing=spacing)
    return _KeyFrames(theta, frames, root, d_angle, k_smooth, spacing)


def _resample_clip(
    scaled: np.ndarray, d: np.ndarray, beta_ref: np.ndarray, key_frames: np.ndarray, grid: int | None, source: str
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The samples n and feet, contact, beta and key frames on ``grid`` samples over the clip (None: the frames)."""
    T = scaled.shape[0]
    n = T if grid is None else int(grid)
    if n < 2:
        raise ReferenceBuildError(f"{source}: grid = {grid}; expected at least 2 samples")
    if n == T:
        return n, scaled, d, beta_ref, key_frames
    u_old = np.linspace(0.0, 1.0, T)
    u_new = np.linspace(0.0, 1.0, n)
    f = scipy.interpolate.interp1d(u_old, scaled, axis=0)(u_new)
    bb = np.interp(u_new, u_old, beta_ref)
    dd = d[np.round(u_new * (T - 1)).astype(int)]
    keys = np.unique(np.round(key_frames * (n - 1) / (T - 1)).astype(np.int64))
    return n, f, dd, bb, keys


def _aperiodic_meta(
    *,
    source: str,
    mapping: str,
    fps: float,
    span: tuple[int, int],
    duration: float,
    stride_range: float,
    lift_range: float,
    gamma: float,
    delta: float,
    n: int,
    smooth: float,
    keys: _KeyFrames,
) -> dict:
    """The aperiodic reference's ``meta``: source, duration, options and the key frames."""
    return {
        "source": source,
        "mapping": mapping,
        "kind": "aperiodic",
        "variant": "raw",
        "fps": f"{fps:g}",
        "frames": f"{span[0]}..{span[1] - 1}",
        "period_s": f"{duration:.6g}",
        "stride_range": f"{stride_range:g}",
        "lift_range": f"{lift_range:g}",
        "gamma": f"{gamma:g}",
        "delta": f"{delta:g}",
        "grid": str(n),
        "smooth_s": f"{smooth:g}",
        "contact_on": "image height",
        "keyframe_delta_angle": f"{keys.delta_angle:g}",
        "keyframe_smooth_frames": f"{keys.smooth:g}",
        "keyframe_min_spacing_frames": str(keys.spacing),
        "keyframe_leg_root": f"{keys.root:g}",
        "keyframe_frames": ",".join(str(int(k)) for k in keys.frames),
        "x11": "False",
        "format_version": str(FORMAT_VERSION),
    }


def _aperiodic_details(
    track: Any,
    raw: np.ndarray,
    pattern: np.ndarray,
    scaled: np.ndarray,
    d: np.ndarray,
    beta: np.ndarray,
    keys: _KeyFrames,
    world_height: np.ndarray,
    source: str,
) -> ReferenceDetails:
    """The aperiodic clip's :class:`ReferenceDetails`: its series on the clip's frames and its key frames."""
    return ReferenceDetails(
        t=np.arange(raw.shape[0]) / float(track.fps),
        raw=raw,
        pattern=pattern,
        scaled=scaled,
        contact=d,
        threshold=np.full((4,), np.nan),
        beta=beta,
        periodic=False,
        theta_mean=keys.theta,
        keyframe_frames=keys.frames,
        world_height=world_height,
        source=source,
    )


# ----------------------------------------------------------------------------------------------
# Save / load
# ----------------------------------------------------------------------------------------------

_ARRAY_FIELDS = ("foot", "contact", "foot_vel", "beta", "period", "keyframes")


def save_reference(ref: Reference, path: str | Path) -> Path:
    """Writes ``ref`` to ``path`` (.npz; the suffix is added if missing) with :data:`FORMAT_VERSION`."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = np.array([list(kv) for kv in ref.meta], dtype=str).reshape(-1, 2)
    np.savez(
        path,
        format_version=np.asarray(FORMAT_VERSION, dtype=np.int64),
        foot=np.asarray(ref.foot, dtype=np.float32),
        contact=np.asarray(ref.contact, dtype=np.float32),
        foot_vel=np.asarray(ref.foot_vel, dtype=np.float32),
        beta=np.asarray(ref.beta, dtype=np.float32),
        period=np.asarray(ref.period, dtype=np.float32),
        keyframes=np.asarray(ref.keyframes, dtype=np.int32),
        periodic=np.asarray(bool(ref.periodic)),
        cycles=np.asarray(int(ref.cycles), dtype=np.int64),
        meta=meta,
    )
    return path


def load_reference(path: str | Path) -> Reference:
    """Reads a reference written by :func:`save_reference`.

    Raises :class:`ReferenceFileError` naming the file, the field and what was expected when the
    file is missing, not an .npz, of another :data:`FORMAT_VERSION`, lacks a field, or a field has
    the wrong shape or values.
    """
    path = Path(path)
    if not path.exists():
        raise ReferenceFileError(f"{path}: no such reference file")
    try:
        z = np.load(path, allow_pickle=False)
        data = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - anything numpy cannot read is "not a reference"
        raise ReferenceFileError(f"{path}: cannot read as .npz ({e}); expected a file written by save_reference") from None

    def need(name: str, expected: str) -> np.ndarray:
        if name not in data:
            raise ReferenceFileError(f"{path}: field {name!r} is missing; expected {expected}")
        return data[name]

    version = need("format_version", f"format_version = {FORMAT_VERSION}")
    if version.shape != () or int(version) != FORMAT_VERSION:
        raise ReferenceFileError(
            f"{path}: field 'format_version' is {version.tolist()}; expected {FORMAT_VERSION} "
            "(rebuild the reference with this version of vian_jax)"
        )
    foot = need("foot", "(n, 4, 2) float foot trajectory")
    if foot.ndim != 3 or foot.shape[1:] != (4, 2) or foot.shape[0] < 2:
        raise ReferenceFileError(f"{path}: field 'foot' has shape {foot.shape}; expected (n, 4, 2) with n >= 2")
    n = foot.shape[0]
    contact = need("contact", f"({n}, 4) contact indicator")
    if contact.shape != (n, 4) or not np.isin(contact, (0.0, 1.0)).all():
        raise ReferenceFileError(f"{path}: field 'contact' has shape {contact.shape}; expected ({n}, 4) of 0/1")
    vel = need("foot_vel", f"({n}, 4, 2) foot velocity")
    if vel.shape != (n, 4, 2):
        raise ReferenceFileError(f"{path}: field 'foot_vel' has shape {vel.shape}; expected ({n}, 4, 2)")
    beta = need("beta", f"({n},) body angle")
    if beta.shape != (n,):
        raise ReferenceFileError(f"{path}: field 'beta' has shape {beta.shape}; expected ({n},)")
    period = need("period", "a scalar duration in seconds")
    if period.shape != () or not float(period) > 0:
        raise ReferenceFileError(f"{path}: field 'period' is {period.tolist()}; expected a positive scalar [s]")
    keys = need("keyframes", "(k,) int key-frame indices")
    if keys.ndim != 1 or not np.issubdtype(keys.dtype, np.integer) or (keys.size and (keys.min() < 0 or keys.max() >= n)):
        raise ReferenceFileError(f"{path}: field 'keyframes' is {keys.dtype}{keys.shape}; expected (k,) ints in 0..{n - 1}")
    periodic = need("periodic", "a boolean scalar")
    if periodic.shape != () or periodic.dtype != bool:
        raise ReferenceFileError(f"{path}: field 'periodic' is {periodic.dtype}{periodic.shape}; expected a boolean scalar")
    meta = need("meta", "(k, 2) string pairs")
    if meta.ndim != 2 or meta.shape[1] != 2 or meta.dtype.kind != "U":
        raise ReferenceFileError(f"{path}: field 'meta' is {meta.dtype}{meta.shape}; expected (k, 2) strings")
    # files written before time-indexed references existed have no 'cycles': one cycle
    cycles = data.get("cycles", np.asarray(1, dtype=np.int64))
    if (cycles.shape != () or not np.issubdtype(cycles.dtype, np.integer) or int(cycles) < 1 or n % int(cycles)
            or (int(cycles) > 1 and not bool(periodic))):
        raise ReferenceFileError(
            f"{path}: field 'cycles' is {cycles.dtype}{cycles.shape} = {cycles.tolist()}; expected an integer >= 1 "
            f"dividing n = {n} (1 for aperiodic references)"
        )
    for name in ("foot", "foot_vel", "beta"):
        if not np.all(np.isfinite(data[name])):
            raise ReferenceFileError(f"{path}: field {name!r} has NaN/inf; expected finite values")
    return Reference(
        foot=jnp.asarray(foot, jnp.float32),
        contact=jnp.asarray(contact, jnp.float32),
        foot_vel=jnp.asarray(vel, jnp.float32),
        beta=jnp.asarray(beta, jnp.float32),
        period=jnp.asarray(period, jnp.float32),
        keyframes=jnp.asarray(keys, jnp.int32),
        periodic=bool(periodic),
        cycles=int(cycles),
        meta=tuple(sorted((str(a), str(b)) for a, b in meta)),
    )


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------


def describe(ref: Reference) -> str:
    """A short human summary: period, duty factors, footfall order (gaits) or key frames (aperiodic)."""
    meta = dict(ref.meta)
    head = f"{meta.get('source', '?')}: {meta.get('kind', '?')} reference, variant {meta.get('variant', '?')}, {ref.n} samples"
    if ref.periodic and ref.cycles > 1:
        head += f" ({ref.cycles} cycles in time, frames {meta.get('time_frames', '?')})"
    if ref.periodic:
        g = gait_summary(ref)
        if meta.get("period_given") == "True":
            how = "given"
        else:
            est = ", ".join(
                f"{label} {meta[key]}"
                for label, key in (
                    ("mean peak distance (paper)", "period_peak_frames"),
                    ("median", "period_median_frames"),
                    ("autocorrelation", "period_acf_frames"),
                )
                if key in meta
            )
            how = f"fold coherence {meta.get('period_confidence', '?')}; {est}"
        contact = meta.get("contact", "height")
        rule = f"gamma {meta.get('gamma', '?')}" if contact == "height" else f"below {meta.get('stance_speed', '?')} of the body speed"
        if meta.get("stance") == "frames":
            rule += f", frame by frame; strides {meta.get('stance_strides', '?').replace(',', ' / ')}"
        return "\n".join(
            [
                head,
                f"  period {g.period:.3f} s ({meta.get('period_frames', '?')} frames at {meta.get('fps', '?')} fps; {how})",
                f"  duty factor ({contact} rule, {rule}) " + ", ".join(f"{n} {d:.2f}" for n, d in zip(FOOT_NAMES, g.duty)),
                "  touch-down phase rel. FR " + ", ".join(f"{n} {o:.2f}" for n, o in zip(FOOT_NAMES, g.offsets)),
                "  footfall order " + " -> ".join(g.order),
            ]
            + [f"  warning: {w}" for w in g.warnings]
        )
    keys = np.asarray(ref.keyframes)
    times = keys * float(ref.dt)
    return "\n".join(
        [
            head,
            f"  duration {float(ref.period):.3f} s; beta_ref from {float(ref.beta[0]):.2f} to "
            f"{float(ref.beta[-1]):.2f} rad (max {float(np.max(ref.beta)):.2f})",
            f"  {keys.size} key frames at samples {keys.tolist()} (t = {', '.join(f'{t:.2f}' for t in times)} s)",
        ]
    )


if __name__ == "__main__":  # python -m vian_jax.reference: the command line is vian_jax.motion.reference_cli
    from vian_jax.motion.reference_cli import main

    sys.exit(main())
