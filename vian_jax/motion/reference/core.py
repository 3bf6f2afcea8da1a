"""The `Reference` record, the contract between the video side and the simulation side: its arrays,
its sampling at a phase (`sample`, `gait_phase`), a hand-made one (`sine_reference`), the errors of
building and reading one, and the other records of the adaptor: a clip's stances (`StanceTimes`),
a gait's figures (`GaitSummary`) and the time series behind a reference (`ReferenceDetails`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.struct
import jax.numpy as jnp
import numpy as np

FOOT_NAMES = ("FR", "FL", "RR", "RL")
#: Bumped whenever the saved layout changes; loading another version is an error.
FORMAT_VERSION = 1
#: Speed threshold delta of the motion reward [m/s]: about a fifth of a typical stance foot speed.
DEFAULT_DELTA = 0.1


@flax.struct.dataclass
class Reference:
    """Reference motion for one clip. Arrays are JAX (or numpy) arrays; see `vian_jax.motion.reference`."""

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


class ReferenceFileError(ValueError):
    """A reference file that cannot be read: the message names the file, the field and what was expected."""


class ReferenceBuildError(ValueError):
    """A clip that cannot be turned into a reference: the message names the file and the problem."""


@dataclasses.dataclass(frozen=True)
class StanceTimes:
    """Touch-downs and lift-offs of each foot on the clip's frames (see :func:`stance_times`)."""

    touchdown: tuple
    """Per foot (FR, FL, RR, RL) an array of touch-down times [frames, sub-frame]."""
    liftoff: tuple
    """Per foot an array of the lift-off time that ends each of those stances [frames]."""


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


def _meta(pairs: dict) -> tuple:
    return tuple(sorted((str(k), str(v)) for k, v in pairs.items()))


def _f32(a: Any) -> jnp.ndarray:
    return jnp.asarray(np.asarray(a, dtype=np.float32))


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
