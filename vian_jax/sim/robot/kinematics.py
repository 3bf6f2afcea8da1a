"""Analytic forward and inverse kinematics of the A1's legs in ``jax.numpy`` (the math lives in
:mod:`vian_jax.sim.legs`, shared with the NumPy controller of :mod:`vian_jax.sim.deploy`).

Conventions (docs/model.md, assets/a1_mjcf/a1_body.xml): positions are of the foot
sphere's centre (site ``{leg}_foot_site``) in the trunk body frame (x forward, y left, z up, origin at
the trunk body's origin, not its centre of mass). Per leg the joint vector is ``q = (abduction, hip,
knee)``; the chain is::

    p = HIP_OFFSETS[leg] + Rx(q0) @ ( (0, side * 0.08505, 0) + Ry(q1) @ ((0, 0, -L1) + Ry(q2) @ (0, 0, -L2)) )

with ``side`` = -1 for the right legs and +1 for the left ones. The knee angle is negative (the knee
points backwards, as on the robot), the hip angle positive when the thigh swings backwards.

The inverse solution assumes the foot lies below the hip in the leg's plane (the whole locomotion
workspace); targets outside the reachable set are projected onto it and reported through the
returned ``clipped`` flag. No NaN comes out for any finite target, and gradients stay finite.

Every function works on arbitrary leading batch dimensions, is jittable and vmappable.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from vian_jax.sim import legs
from vian_jax.sim.robot import constants as c

#: The A1's legs (FR, FL, RR, RL) for the shared FK/IK of :mod:`vian_jax.sim.legs`.
GEOMETRY = legs.LegGeometry(
    hip_offsets=c.HIP_OFFSETS, leg_sides=c.LEG_SIDES, hip_length=c.HIP_LENGTH, l_thigh=c.L_THIGH, l_calf=c.L_CALF,
    joint_lower=c.JOINT_LOWER[:3], joint_upper=c.JOINT_UPPER[:3],
)


def leg_fk(q: jax.Array, leg: int | jax.Array) -> jax.Array:
    """Foot-centre position of one leg in the trunk frame.

    Args:
        q: joint angles (..., 3) = (abduction, hip, knee) [rad].
        leg: leg index 0..3 (FR, FL, RR, RL); an integer array broadcasts against ``q[..., 0]``.

    Returns:
        Position (..., 3) [m].
    """
    return legs.leg_fk(q, leg, GEOMETRY, jnp)


def feet_fk(q12: jax.Array) -> jax.Array:
    """Foot-centre positions of all four legs in the trunk frame.

    Args:
        q12: joint angles (..., 12) in JOINT_NAMES order.

    Returns:
        Positions (..., 4, 3), legs FR, FL, RR, RL [m].
    """
    q = jnp.asarray(q12).reshape(*jnp.shape(q12)[:-1], 4, 3)
    return leg_fk(q, jnp.arange(4))


def leg_ik(p: jax.Array, leg: int | jax.Array) -> tuple[jax.Array, jax.Array]:
    """Joint angles that put one leg's foot centre at ``p`` (trunk frame), analytically.

    Abduction comes from the y-z projection of the hip-relative target and the 0.08505 m hip
    offset, then the hip and knee from the planar two-link solution with the knee bent backwards
    (negative knee angle). Targets closer to the abduction axis than the hip offset, or outside the
    leg-length band the knee's range allows, are projected onto the reachable set; the joint angles
    are then clipped to their ranges.

    Args:
        p: target positions (..., 3) [m] in the trunk frame.
        leg: leg index 0..3 (FR, FL, RR, RL); an integer array broadcasts against ``p[..., 0]``.

    Returns:
        ``(q, clipped)``: joint angles (..., 3) = (abduction, hip, knee) [rad], and a bool (...)
        that is True where the target was not reachable and ``leg_fk(q)`` differs from ``p``.
    """
    return legs.leg_ik(p, leg, GEOMETRY, jnp)


def feet_ik(p43: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Inverse kinematics of all four legs.

    Args:
        p43: foot-centre targets (..., 4, 3) in the trunk frame, legs FR, FL, RR, RL [m].

    Returns:
        ``(q12, clipped)``: joint angles (..., 12) in JOINT_NAMES order, and bool (..., 4).
    """
    p43 = jnp.asarray(p43)
    if p43.shape[-2:] != (4, 3):
        raise ValueError(f"feet_ik: p43 must have shape (..., 4, 3), got {p43.shape}")
    q, clipped = leg_ik(p43, jnp.arange(4))
    return q.reshape(*q.shape[:-2], 12), clipped
