"""Far-side feet of a near-side-only clip, built from the near side half a cycle later.

A side-view video usually shows, and a pose estimator labels, only the limbs nearer the camera.
In a **symmetric gait** (walk, trot, pace: the left and right legs do the same thing half a cycle
apart) the far-side foot is its near-side partner shifted by half a gait period:

    foot_far(t) = foot_near(t + P/2)   (in the body frame; where t + P/2 runs past the clip's end,
                                        foot_near(t - P/2), the same phase one cycle earlier)

taken in the animal's body frame (head-rump line, `to_body_frame`) and put back in the image with
the frame's own body origin and angle, so the built foot moves over the ground as its partner did.
P is the gait period measured from the near feet (`vian_jax.motion.period.estimate_period`, on
their level-frame series as the reference measures it: forward from the body origin, image height), or
the one given.

This is wrong for **asymmetric gaits** (canter, gallop: the legs of a pair land close together,
not half a cycle apart, and the body pitches once per stride). `check_symmetric` refuses them: in a
symmetric gait the body (its pitch and height) repeats every half cycle, since the two halves of
the stride mirror each other; in a canter or gallop it repeats only once per stride.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vian_jax.motion.keypoints.body import body_angle, body_origin, to_body_frame
from vian_jax.motion.keypoints.errors import KeypointsError
from vian_jax.motion.keypoints.mapping import PARTNER, ROLES

#: A body motion whose half-cycle fold explains less than this fraction of what the full-cycle
#: fold does is an asymmetric gait (refused). Side views of the dog mocap takes: pace (walk00) 0.71,
#: trot (walk04) 0.75, canter (run02) 0.00 (docs/keypoints.md, "Near side only").
MIN_HALF_CYCLE_RATIO = 0.35
#: Below this full-cycle coherence the body barely moves with the stride: symmetry is not judged
#: (the canter: 0.93; the trot 0.13, the mouse on a beam 0.10).
MIN_BODY_COHERENCE = 0.15


@dataclass(frozen=True)
class FarSide:
    """What `build_far_side` did: the feet built, from which partner, with what shift."""

    built: tuple[str, ...]
    """Roles built (e.g. ("FR", "RR"))."""
    period_s: float
    """The gait period used [s]."""
    period_given: bool
    half_cycle_ratio: float
    """The symmetry measure (`check_symmetric`); NaN where the body barely moves with the stride."""
    by_steps: bool = False
    """The period is the near feet's median step cycle (`vian_jax.motion.period.step_cycles`)."""

    def describe(self) -> str:
        pairs = ", ".join(f"{r} = {PARTNER[r]} half a cycle later" for r in self.built)
        how = "given" if self.period_given else ("measured from the near feet's step cycles" if self.by_steps
                                                 else "measured from the near feet")
        sym = (
            f"half-cycle ratio {self.half_cycle_ratio:.2f}: symmetric"
            if np.isfinite(self.half_cycle_ratio)
            else "symmetry not judged: the body barely moves with the stride; valid for a walk, trot or pace only"
        )
        return f"far-side feet inferred (not seen): {pairs} (period {self.period_s:.3f} s, {how}; {sym})"


def build_far_side(
    xy: np.ndarray, built: tuple[str, ...], fps: float, source: str, period_s: float | None = None
) -> tuple[np.ndarray, FarSide]:
    """The (T, 6, 2) track (y up) with the feet `built` made from their partners (module docstring).

    Raises:
        KeypointsError: the period cannot be measured from the near feet, or the gait is asymmetric.
    """
    from vian_jax.motion import period as period_lib

    head, rump = xy[:, 0], xy[:, 1]
    facing = 1.0 if np.nanmedian(head[:, 0] - rump[:, 0]) >= 0 else -1.0
    mirror = np.array([facing, 1.0])
    h, r = head * mirror, rump * mirror
    beta, origin = body_angle(h, r), body_origin(h, r)
    near = [ROLES.index(PARTNER[f]) for f in built]
    feet_b = to_body_frame(xy[:, near] * mirror, origin[:, None], beta[:, None])
    if period_s is None:
        level = xy[:, near] * mirror  # the series the reference measures its period on (level_feet)
        level[..., 0] -= origin[:, None, 0]
        try:
            est = period_lib.estimate_period(level, fps, source=source, forward=level[..., 0])
        except period_lib.PeriodError as e:
            raise KeypointsError(f"cannot infer the far-side feet {list(built)}: {e}") from None
        p, given, by_steps = float(est.frames), False, est.by_steps
    else:
        p, given, by_steps = float(period_s) * fps, True, False
    ratio = check_symmetric(beta, origin, p, source, built)
    shifted = shift_half_cycle(feet_b, p)
    out = np.array(xy, dtype=np.float64, copy=True)
    for k, f in enumerate(built):
        out[:, ROLES.index(f)] = from_body_frame(shifted[:, k], origin, beta) * mirror
    return out, FarSide(tuple(built), p / fps, given, ratio, by_steps)


def shift_half_cycle(y: np.ndarray, period_frames: float) -> np.ndarray:
    """(T, ...) `y` at t + P/2 (linear interpolation), or at t - P/2 where t + P/2 runs past the end."""
    T = y.shape[0]
    t = np.arange(T, dtype=np.float64)
    half = 0.5 * period_frames
    at = np.where(t + half <= T - 1, t + half, t - half)
    flat = y.reshape(T, -1)
    out = np.full_like(flat, np.nan)
    for j in range(flat.shape[1]):
        ok = np.isfinite(flat[:, j])
        if ok.sum() >= 2:
            v = np.interp(at, t[ok], flat[ok, j])
            v[(at < t[ok][0]) | (at > t[ok][-1])] = np.nan
            out[:, j] = v
    return out.reshape(y.shape)


def from_body_frame(points: np.ndarray, origin: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """The inverse of `to_body_frame`: body-frame (x_b, y_b) back to image coordinates."""
    c, s = np.cos(beta), np.sin(beta)
    xb, yb = points[..., 0], points[..., 1]
    return np.stack([xb * c - yb * s, xb * s + yb * c], axis=-1) + origin


def half_cycle_ratio(beta: np.ndarray, origin: np.ndarray, period_frames: float) -> tuple[float, float]:
    """(ratio, full): how much of the body's motion (pitch beta and origin height) repeats every half
    cycle, as a fraction of what repeats every cycle (`fold_coherence` at P/2 over P), and the
    coherence at P."""
    from vian_jax.motion import period as period_lib

    body = np.stack([beta, origin[:, 1]], axis=-1)
    full = period_lib.fold_coherence(body, period_frames)
    half = period_lib.fold_coherence(body, 0.5 * period_frames)
    if not np.isfinite(full) or full <= 0:
        return float("nan"), float(full)
    return float(max(half, 0.0) / full), float(full)


def check_symmetric(beta: np.ndarray, origin: np.ndarray, period_frames: float, source: str, built: tuple[str, ...]) -> float:
    """The half-cycle ratio (`half_cycle_ratio`); raises for an asymmetric gait (canter, gallop)."""
    ratio, full = half_cycle_ratio(beta, origin, period_frames)
    if np.isfinite(ratio) and full >= MIN_BODY_COHERENCE and ratio < MIN_HALF_CYCLE_RATIO:
        raise KeypointsError(
            f"{source}: the body's pitch and height repeat once per stride, not every half stride (half-cycle "
            f"ratio {ratio:.2f} < {MIN_HALF_CYCLE_RATIO}): an asymmetric gait (canter or gallop), whose far-side "
            f"feet {list(built)} cannot be inferred from the near side; map all four feet, or use a walk, trot or pace"
        )
    return ratio if full >= MIN_BODY_COHERENCE else float("nan")
