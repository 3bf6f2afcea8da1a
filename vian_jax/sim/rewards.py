"""Reward terms of the paper (section "Consistency Reward"), one pure function per equation.

Every function broadcasts over leading axes (batch, feet) and works under jit, vmap and grad.
The reading of each equation follows docs/paper.md; the environments combine the
terms with weights from their configuration (vian_jax/tasks/gait/env.py).

Besides the paper's terms this module holds two evaluation measures (not rewards) used by the
environments' metrics: :func:`stamp_consistency` and :func:`movement_consistency`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: Norms below this count as zero in :func:`motion` (keeps the cosine and its gradient finite).
_EPS = 1e-8


def lin_velocity(v_x: jax.Array, target: float = 0.3) -> jax.Array:
    """r_lin = exp(-5 (v_x - target)^2) if v_x < target else 1 (v_x: forward speed [m/s])."""
    v_x = jnp.asarray(v_x)
    return jnp.where(v_x < target, jnp.exp(-5.0 * jnp.square(v_x - target)), 1.0)


def yaw_rate(w_yaw: jax.Array) -> jax.Array:
    """r_ang = exp(-3 w_yaw^2) (w_yaw: yaw rate [rad/s])."""
    return jnp.exp(-3.0 * jnp.square(jnp.asarray(w_yaw)))


def body_posture(v_y: jax.Array, roll: jax.Array, yaw: jax.Array) -> jax.Array:
    """r_body = exp(-3 v_y^2) + exp(-3 (roll^2 + yaw^2)) (v_y [m/s], roll and yaw [rad]).

    The paper writes (roll + yaw)^2, which leaves roll = -yaw unpunished; docs/paper.md reads it
    as the sum of squares.
    """
    return jnp.exp(-3.0 * jnp.square(v_y)) + jnp.exp(-3.0 * (jnp.square(roll) + jnp.square(yaw)))


def stamp(d: jax.Array, p: jax.Array) -> jax.Array:
    """Stamp consistency r_s^i = -1 where the animal's foot is up (d = 0) and the robot's is down (p = 1).

    d: reference contact indicator, p: robot contact indicator, both 0/1 (or booleans) per foot;
    values are thresholded at 0.5. Returns 0 everywhere else (docs/paper.md: the paper's
    "d = 0 or p = 1" read literally would punish every stance step). The gait env sums it over feet
    (r_f = sum_i r_s^i).
    """
    d_up = jnp.asarray(d) < 0.5
    p_down = jnp.asarray(p) > 0.5
    return jnp.where(d_up & p_down, -1.0, 0.0)


def motion(v_ref: jax.Array, v_robot: jax.Array, delta: float) -> jax.Array:
    """Motion consistency r_m^i: 0 where |v_ref| < delta, else cos(angle between v_ref and v_robot).

    Velocities lie on the last axis (e.g. (..., 4, 2): per foot (forward, height) [m/s]); the
    result drops that axis. The cosine is 0 where the robot's velocity is zero, and its gradient
    stays finite there. The gait env sums it over feet (r_g = sum_i r_m^i).
    """
    v_ref = jnp.asarray(v_ref)
    v_robot = jnp.asarray(v_robot)
    ref_sq = jnp.sum(jnp.square(v_ref), axis=-1)
    rob_sq = jnp.sum(jnp.square(v_robot), axis=-1)
    dot = jnp.sum(v_ref * v_robot, axis=-1)
    denom_sq = ref_sq * rob_sq
    ok = denom_sq > _EPS**2
    cos = dot / jnp.sqrt(jnp.where(ok, denom_sq, 1.0))
    active = jnp.sqrt(ref_sq) >= delta
    return jnp.where(active & ok, cos, 0.0)


def angle(beta_ref: jax.Array, beta: jax.Array) -> jax.Array:
    """Angle consistency r_a = exp(-5 (beta_ref - beta)^2) (body pitch angles [rad])."""
    return jnp.exp(-5.0 * jnp.square(jnp.asarray(beta_ref) - jnp.asarray(beta)))


def stamp_consistency(d: jax.Array, p: jax.Array) -> jax.Array:
    """Evaluation measure: fraction of feet (last axis) whose robot contact equals the reference's."""
    match = (jnp.asarray(d) > 0.5) == (jnp.asarray(p) > 0.5)
    return jnp.mean(match.astype(jnp.float32), axis=-1)


def movement_consistency(v_ref: jax.Array, v_robot: jax.Array, delta: float) -> tuple[jax.Array, jax.Array]:
    """Evaluation measure: mean of :func:`motion` over the feet where |v_ref| >= delta.

    Velocities as in :func:`motion`, feet on the second-to-last axis. Returns (mean cosine, number
    of active feet); the mean is 0 where no foot is active, so an episode average should weight
    each step by its count.
    """
    v_ref = jnp.asarray(v_ref)
    active = (jnp.linalg.norm(v_ref, axis=-1) >= delta).astype(jnp.float32)
    count = jnp.sum(active, axis=-1)
    total = jnp.sum(motion(v_ref, v_robot, delta) * active, axis=-1)
    return total / jnp.maximum(count, 1.0), count
