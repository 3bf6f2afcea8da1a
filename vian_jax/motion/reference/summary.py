"""The gait figures of a periodic reference (`gait_summary`): duty factors, touch-down phases,
footfall order and their contradictions, and the short text of any reference (`describe`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from vian_jax.motion.reference.checks import gait_checks
from vian_jax.motion.reference.contact import (
    contact_from_height,
    contact_rule,
    DEFAULT_GAMMA,
    DEFAULT_STANCE_SPEED,
    stance_onsets,
    stance_speed_score,
)
from vian_jax.motion.reference.core import FOOT_NAMES, GaitSummary, Reference
from vian_jax.motion.reference.stance import _circular_mean
from vian_jax.motion.reference.timed import fold_time_reference


def _floats(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split(",")], dtype=np.float64)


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
            if meta.get("period_from") == "step cycles":
                how = f"the feet's median step cycle, their fold being irregular: {how}"
            elif meta.get("period_step_frames", "nan") != "nan":
                how += f", step cycles {meta['period_step_frames']}"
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
