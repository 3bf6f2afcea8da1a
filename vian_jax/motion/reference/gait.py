"""The motion adaptor for a gait clip (`build_reference`): keypoint track -> one-cycle `Reference`,
step by step (docs/reference.md)."""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import numpy as np

from vian_jax.motion.reference.checks import GaitWarning
from vian_jax.motion.reference.clip import _as_track, _body_span, gait_series, ground_line, ground_speed, GROUNDS
from vian_jax.motion.reference.contact import (
    contact_from_height,
    contact_from_stance,
    contact_rule,
    CONTACTS,
    DEFAULT_GAMMA,
    DEFAULT_STANCE_SPEED,
    stance_onsets,
)
from vian_jax.motion.reference.core import (
    _reference,
    DEFAULT_DELTA,
    FOOT_NAMES,
    FORMAT_VERSION,
    Reference,
    ReferenceBuildError,
    ReferenceDetails,
    StanceTimes,
)
from vian_jax.motion.reference.fold import (
    _scale_pattern,
    DEFAULT_LIFT_RANGE,
    DEFAULT_STRIDE_RANGE,
    fold_cycles,
    foot_velocity,
)
from vian_jax.motion.reference.stance import (
    _circular_mean,
    ground_speed_score,
    stance_figures_frames,
    stance_times,
)
from vian_jax.motion.reference.summary import gait_summary

#: Samples of the folded gait cycle.
DEFAULT_GRID = 100
#: X-11 seasonal filter.
DEFAULT_SEASONAL_MA = "s3x5"
#: X-11 extreme-value limits (X-13's default).
DEFAULT_SIGMA_LIMITS = (1.5, 2.5)
#: Slowest body speed over the ground of a gait [body lengths per second]: the slowest clip we hold,
#: a mouse on a beam, moves 1.15; a standing animal's tracking noise reads 0.02, one swaying in place
#: at a tenth of the horse walk's motion 0.07.
MIN_WALK_SPEED = 0.2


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
    warned about (:class:`GaitWarning`). A near-side clip's far-side feet (``inferred``: built from
    their partners, `vian_jax.motion.keypoints.nearside`) hold nothing of their own: the period is
    measured from the near feet alone, the built feet are rebuilt half of it after their partners,
    and their stances, duty factors and touch-down phases are their partners' half a cycle later;
    so the same feet mapped as the left or the right side give mirror images.

    Args:
        track_or_keypoints: a :class:`vian_jax.motion.keypoints.Keypoints` or its ``BodyTrack``.
        trend_ma: Henderson length for X-11's trend; default :func:`vian_jax.motion.period.default_trend_ma`.
        return_details: also return the :class:`ReferenceDetails` (time series for the figures).

    Raises:
        vian_jax.motion.period.PeriodError: the clip's period cannot be trusted (names the file and numbers).
        ReferenceBuildError: the clip cannot be used (names the file and the problem).
    """
    track, source, mapping = _as_track(track_or_keypoints)
    inferred = tuple(track.inferred)
    track, span = _body_span(track, source)
    fps = float(track.fps)
    raw = gait_series(track, frame)
    _check_gait_options(source, grid, ground, contact)
    _check_walks(track, source)
    near = [i for i, f in enumerate(FOOT_NAMES) if f not in inferred]
    est = _gait_period(raw[:, near], fps, period, source)  # built feet hold nothing the near ones do not
    p = est.frames
    if inferred:
        track = _far_side_at_period(track, inferred, p)
        raw = gait_series(track, frame)
    raw, ground_on = _ground_heights(raw, p, frame, ground)
    stance = _clip_stance(raw, p, contact, stance_speed)
    if stance is not None and inferred:
        stance = _far_side_stance(stance, inferred, p)
    raw, missing = _fill_feet(raw, p, source)
    pattern, decomposition = _motion_pattern(raw, p, use_x11, min_samples, seasonal_ma, trend_ma, sigma_limits)
    scaled = _scale_pattern(pattern, stride_range, lift_range, source)
    fold = _fold_pattern(scaled, p, grid, 0.0, contact, gamma, stance_speed)
    t0 = _phase_zero(fold, p, stance)
    fold = _fold_pattern(scaled, p, grid, t0, contact, gamma, stance_speed)
    d, stance_meta = (fold.d, {}) if stance is None else _stance_contact(stance, p, fold.d, fold.signal, fold.thr, inferred)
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


def _check_walks(track: Any, source: str) -> None:
    """ReferenceBuildError when the body barely moves over the ground (`MIN_WALK_SPEED`): the feet's
    motion is then tracking noise, and a period measured or given would fold noise into a gait."""
    speed = ground_speed(track)
    if np.isfinite(speed) and speed < MIN_WALK_SPEED:
        raise ReferenceBuildError(
            f"{source}: the animal does not walk in the clip: its body moves over the ground at {speed:.3f} body "
            f"lengths per second (median over 0.5 s; a gait moves at least {MIN_WALK_SPEED:g}, a horse's walk about "
            "1), so its feet show tracking noise, not steps: no gait period can be measured or given; use a clip "
            "(or frames=START:STOP) in which the animal walks"
        )


def _gait_period(raw: np.ndarray, fps: float, period: float | None, source: str) -> Any:
    """The clip's :class:`vian_jax.motion.period.PeriodEstimate`: estimated from ``raw``, or ``period`` [s] checked."""
    from vian_jax.motion import period as period_lib

    T = raw.shape[0]
    if period is None:
        return period_lib.estimate_period(raw.reshape(T, -1), fps, source=source, forward=raw[..., 0])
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
        "period_step_frames": f"{est.step_frames:.6g}",
        "period_from": "given" if period_given else ("step cycles" if est.by_steps else "fold"),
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


def _far_side_at_period(track: Any, inferred: tuple[str, ...], p: float) -> Any:
    """``track`` with each far-side foot ``inferred`` rebuilt as its near-side partner half of the
    reference's period ``p`` [frames] later, in the body frame (as the keypoints built it,
    `vian_jax.motion.keypoints.nearside`, but at the period the reference folds with)."""
    import dataclasses

    from vian_jax.motion.keypoints.mapping import PARTNER
    from vian_jax.motion.keypoints.nearside import shift_half_cycle

    feet = np.array(track.feet, dtype=np.float64, copy=True)
    built = [FOOT_NAMES.index(f) for f in inferred]
    feet[:, built] = shift_half_cycle(feet[:, [FOOT_NAMES.index(PARTNER[f]) for f in inferred]], p)
    return dataclasses.replace(track, feet=feet)


def _far_side_stance(stance: StanceTimes, inferred: tuple[str, ...], p: float) -> StanceTimes:
    """``stance`` with each far-side foot's stances those of its partner half a cycle earlier (the
    built foot at t is its partner at t + p/2), where they fall inside the clip."""
    from vian_jax.motion.keypoints.mapping import PARTNER

    td, lo = list(stance.touchdown), list(stance.liftoff)
    for f in inferred:
        i, j = FOOT_NAMES.index(f), FOOT_NAMES.index(PARTNER[f])
        keep = np.asarray(stance.touchdown[j]) - 0.5 * p >= 0.0
        td[i] = np.asarray(stance.touchdown[j])[keep] - 0.5 * p
        lo[i] = np.asarray(stance.liftoff[j])[keep] - 0.5 * p
    return StanceTimes(tuple(td), tuple(lo))


def _stance_figures(stance: StanceTimes, p: float, inferred: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`stance_figures_frames`; with far-side feet ``inferred``, from the near feet alone: the
    touch-down phases measured after a near fore foot's, each built foot its partner's duty factor
    and phase plus half a cycle, then all phases after FR's. So the same feet mapped as the left or
    the right side give mirror images."""
    if not inferred:
        return stance_figures_frames(stance, p)
    from vian_jax.motion.keypoints.mapping import PARTNER

    a = next(i for i, f in enumerate(FOOT_NAMES[:2]) if f not in inferred)  # a near fore foot
    order = [a] + [i for i in range(len(FOOT_NAMES)) if i != a]
    duty_o, phase_o, strides_o = stance_figures_frames(
        StanceTimes(tuple(stance.touchdown[i] for i in order), tuple(stance.liftoff[i] for i in order)), p)
    back = np.argsort(order)
    duty, phase, strides = duty_o[back], phase_o[back], strides_o[back]
    for f in inferred:
        i, j = FOOT_NAMES.index(f), FOOT_NAMES.index(PARTNER[f])
        duty[i], strides[i], phase[i] = duty[j], strides[j], np.mod(phase[j] + 0.5, 1.0)
    return duty, np.mod(phase - phase[0], 1.0), strides


def _stance_contact(
    stance: StanceTimes, p: float, d: np.ndarray, signal: np.ndarray, thr: np.ndarray, inferred: tuple[str, ...] = ()
) -> tuple[np.ndarray, dict]:
    """The one-cycle contact (n, F) from the clip's :class:`StanceTimes` (:func:`stance_figures_frames`,
    :func:`contact_from_stance`), and its figures for ``meta``. A foot with no whole stride or no
    touch-down after one of FR's keeps the fold's contact ``d`` (its signal and threshold for the touch-down).
    Far-side feet ``inferred`` take their partner's figures half a cycle later (:func:`_stance_figures`)."""
    duty, phase, strides = _stance_figures(stance, p, inferred)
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
