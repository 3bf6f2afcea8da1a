"""The motion adaptor for an aperiodic clip such as a backflip (`build_aperiodic_reference`): the
whole clip, no X-11, no folding, with its key frames (:mod:`vian_jax.motion.keyframes`)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import scipy.interpolate
import scipy.ndimage

from vian_jax.motion.reference.clip import _as_track, _finite_span, world_feet
from vian_jax.motion.reference.contact import contact_from_height, DEFAULT_GAMMA
from vian_jax.motion.reference.core import (
    _reference,
    DEFAULT_DELTA,
    FORMAT_VERSION,
    Reference,
    ReferenceBuildError,
    ReferenceDetails,
)
from vian_jax.motion.reference.fold import _scale_pattern, DEFAULT_LIFT_RANGE, DEFAULT_STRIDE_RANGE, foot_velocity

#: Gaussian smoothing of the raw foot series of aperiodic clips (no X-11 there) [s, std].
DEFAULT_APERIODIC_SMOOTH_S = 0.05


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
