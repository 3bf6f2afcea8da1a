"""The A1 leg's analytic forward and inverse kinematics, written once against an array module.

Every function takes ``xp``, the array module to compute with: ``jax.numpy`` in the MJX
environments (through :mod:`vian_jax.sim.robot.kinematics`, which binds the A1's geometry) and
``numpy`` in the deployed controller (:mod:`vian_jax.sim.deploy`, which reads the geometry from the
exported JSON). This module imports NumPy only, so the controller runs without JAX; both paths
evaluate the same expressions (the conventions and the chain are in vian_jax/sim/robot/kinematics.py).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

_EPS = 1e-9
#: Relative slack before a clamp counts as "clipped" (float32 round-off of reachable targets).
CLIP_TOL = 1e-5


@dataclasses.dataclass(frozen=True)
class LegGeometry:
    """Lengths, offsets and joint ranges of the four legs (FR, FL, RR, RL) [m, rad]."""

    hip_offsets: np.ndarray
    """(4, 3) trunk origin -> hip abduction joint."""
    leg_sides: np.ndarray
    """(4,) -1 for the right legs, +1 for the left ones."""
    hip_length: float
    """|hip -> thigh joint| along y."""
    l_thigh: float
    """Thigh -> knee."""
    l_calf: float
    """Knee -> foot centre."""
    joint_lower: np.ndarray
    """(3,) lower limits of (abduction, hip, knee)."""
    joint_upper: np.ndarray
    """(3,) upper limits of (abduction, hip, knee)."""

    def leg_length_range(self) -> tuple[float, float]:
        """|hip flexion joint -> foot| in the leg plane at the knee's limits (shortest, longest)."""
        l1, l2 = self.l_thigh, self.l_calf
        lengths = [float(np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(k))) for k in (self.joint_lower[2], self.joint_upper[2])]
        return min(lengths), max(lengths)

    def to_json(self) -> dict[str, Any]:
        """Plain lists and floats (the exported controller's JSON)."""
        return {f.name: np.asarray(getattr(self, f.name)).tolist() for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "LegGeometry":
        """Inverse of :meth:`to_json`."""
        return cls(**{f.name: (np.asarray(d[f.name], np.float64) if f.type != "float" else float(d[f.name]))
                      for f in dataclasses.fields(cls)})


def _safe_sqrt(x, xp):
    """sqrt(max(x, 0)) with a finite gradient at and below zero."""
    pos = x > _EPS
    return xp.where(pos, xp.sqrt(xp.where(pos, x, 1.0)), 0.0)


def _safe_atan2(y, x, xp):
    """atan2 with a finite (zero) gradient at the origin, where it returns 0."""
    zero = (xp.abs(x) < _EPS) & (xp.abs(y) < _EPS)
    return xp.where(zero, 0.0, xp.arctan2(xp.where(zero, 0.0, y), xp.where(zero, 1.0, x)))


def _leg_params(geo: LegGeometry, leg, xp):
    leg = xp.asarray(leg)
    if not np.issubdtype(leg.dtype, np.integer):
        raise TypeError(f"leg must be an integer index 0..3 (FR, FL, RR, RL), got dtype {leg.dtype}")
    return xp.asarray(geo.hip_offsets)[leg], xp.asarray(geo.leg_sides)[leg]


def leg_fk(q, leg, geo: LegGeometry, xp):
    """Foot-centre position (..., 3) in the trunk frame of joint angles q (..., 3) of leg(s) ``leg``."""
    q = xp.asarray(q)
    offset, side = _leg_params(geo, leg, xp)
    q0, q1, q2 = q[..., 0], q[..., 1], q[..., 2]
    x = -geo.l_thigh * xp.sin(q1) - geo.l_calf * xp.sin(q1 + q2)
    z = -geo.l_thigh * xp.cos(q1) - geo.l_calf * xp.cos(q1 + q2)
    y = side * geo.hip_length
    cos0, sin0 = xp.cos(q0), xp.sin(q0)
    return xp.stack([x, y * cos0 - z * sin0, y * sin0 + z * cos0], axis=-1) + offset


def leg_ik(p, leg, geo: LegGeometry, xp):
    """Joint angles (..., 3) putting the foot of leg(s) ``leg`` at ``p`` (..., 3), and a clipped flag (...).

    See vian_jax.sim.robot.kinematics.leg_ik for the solution and the projection of unreachable targets.
    """
    p = xp.asarray(p)
    offset, side = _leg_params(geo, leg, xp)
    r = p - offset
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    d = geo.hip_length
    len_min, len_max = geo.leg_length_range()

    # abduction: (y, z) = Rx(q0) (side*d, zp) with zp <= 0 the leg-plane height
    ryz2 = y * y + z * z
    clip_yz = ryz2 < d * d * (1.0 - CLIP_TOL)
    zp = -_safe_sqrt(ryz2 - d * d, xp)
    q0 = _safe_atan2(z, y, xp) - _safe_atan2(zp, side * d, xp)
    q0 = xp.mod(q0 + np.pi, 2.0 * np.pi) - np.pi

    # planar two-link: foot at (x, zp) from the hip flexion joint
    leg_len = _safe_sqrt(x * x + zp * zp, xp)
    clip_len = (leg_len < len_min * (1.0 - CLIP_TOL)) | (leg_len > len_max * (1.0 + CLIP_TOL))
    leg_len = xp.clip(leg_len, len_min, len_max)
    l1, l2 = geo.l_thigh, geo.l_calf
    cos_knee = (leg_len**2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = -xp.arccos(xp.clip(cos_knee, -1.0, 1.0))
    phi = _safe_atan2(-x, -zp, xp)  # direction of the hip->foot line, 0 straight down
    psi = xp.arctan2(l2 * xp.sin(q2), l1 + l2 * xp.cos(q2))  # same in the thigh's frame
    q1 = phi - psi

    q = xp.stack([q0, q1, q2], axis=-1)
    lower, upper = xp.asarray(geo.joint_lower), xp.asarray(geo.joint_upper)
    q_clipped = xp.clip(q, lower, upper)
    clip_range = xp.any(xp.abs(q_clipped - q) > CLIP_TOL, axis=-1)
    return q_clipped, clip_yz | clip_len | clip_range


def feet_fk(q12, geo: LegGeometry, xp):
    """Foot-centre positions (..., 4, 3) of joint angles (..., 12) (legs FR, FL, RR, RL)."""
    q = xp.asarray(q12)
    return leg_fk(q.reshape(*q.shape[:-1], 4, 3), xp.arange(4), geo, xp)


def feet_ik(p43, geo: LegGeometry, xp):
    """Joint angles (..., 12) and per-foot clipped flags (..., 4) of foot targets (..., 4, 3)."""
    p43 = xp.asarray(p43)
    if p43.shape[-2:] != (4, 3):
        raise ValueError(f"feet_ik: p43 must have shape (..., 4, 3), got {p43.shape}")
    q, clipped = leg_ik(p43, xp.arange(4), geo, xp)
    return q.reshape(*q.shape[:-2], 12), clipped
