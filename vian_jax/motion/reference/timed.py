"""The time-indexed reference (``reference.index=time``): the clip's own gait cycles one after
another (`time_reference`), and its one-cycle view (`fold_time_reference`)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from vian_jax.motion.reference.contact import (
    contact_from_height,
    contact_from_speed,
    DEFAULT_GAMMA,
    DEFAULT_STANCE_SPEED,
)
from vian_jax.motion.reference.core import _f32, _meta, Reference, ReferenceBuildError, ReferenceDetails
from vian_jax.motion.reference.fold import foot_velocity, unfold_cycles, whole_cycles
from vian_jax.motion.reference.stance import stance_in_time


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
