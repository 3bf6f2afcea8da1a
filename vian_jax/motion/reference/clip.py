"""The clip made ready for the adaptor: the track of a `Keypoints` or `BodyTrack`, cut to the frames
worth using, its feet in the level or the body frame, and the ground line under them."""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np
import scipy.ndimage

from vian_jax.motion.reference.core import ReferenceBuildError

FRAMES = ("level", "body")
#: What foot heights are measured against in the level frame: the stance feet's ground line, or the image row.
GROUNDS = ("stance", "image")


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


def ground_speed(track: Any, window_s: float = 0.5) -> float:
    """The body's speed over the ground [body lengths per second]: the median magnitude, over windows of
    `window_s`, of the body origin's forward velocity minus that of the lowest foot (which stands, so a
    panning camera cancels); tracking noise averages out in the window. NaN without a foot."""
    w = world_feet(track)
    y = w[..., 1]
    if not np.isfinite(y).any():
        return float("nan")
    floor = np.nanpercentile(np.where(np.isfinite(y), y, np.nan), 10, axis=0)
    h = np.where(np.isfinite(y), y - floor, np.inf)[:-1]
    vx = np.diff(w[..., 0], axis=0)
    lowest = vx[np.arange(vx.shape[0]), np.argmin(h, axis=1)]
    travel = np.diff(np.asarray(track.origin, dtype=np.float64)[:, 0]) - lowest
    ok = np.isfinite(travel)
    if not ok.any():
        return float("nan")
    n = max(1, int(round(window_s * float(track.fps))))
    num = scipy.ndimage.uniform_filter1d(np.where(ok, travel, 0.0), n, mode="nearest")
    den = scipy.ndimage.uniform_filter1d(ok.astype(np.float64), n, mode="nearest")
    smooth = np.where(den > 0.5, num / np.maximum(den, 1e-9), np.nan)
    return float(np.nanmedian(np.abs(smooth))) * float(track.fps) / float(track.body_length)


def world_feet(track: Any) -> np.ndarray:
    """(T, 4, 2) feet back in the (facing-corrected) image frame, y up [px]: origin + R(beta) foot."""
    b = np.asarray(track.beta, dtype=np.float64)[:, None]
    fx, fz = track.feet[..., 0], track.feet[..., 1]
    c, s = np.cos(b), np.sin(b)
    x = fx * c - fz * s
    y = fx * s + fz * c
    return np.stack([x, y], axis=-1) + np.asarray(track.origin, dtype=np.float64)[:, None, :]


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
