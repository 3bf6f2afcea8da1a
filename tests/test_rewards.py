"""Reward terms against values computed by hand (paper section "Consistency Reward")."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vian_jax.sim import rewards


def test_lin_velocity():
    # v < 0.3: exp(-5 (v - 0.3)^2); v >= 0.3: 1.
    v = jnp.array([0.0, 0.1, 0.3, 0.5, -0.2])
    expected = [math.exp(-5 * 0.09), math.exp(-5 * 0.04), 1.0, 1.0, math.exp(-5 * 0.25)]
    np.testing.assert_allclose(rewards.lin_velocity(v), expected, rtol=1e-6)
    np.testing.assert_allclose(rewards.lin_velocity(0.2, target=0.5), math.exp(-5 * 0.09), rtol=1e-6)
    assert float(rewards.lin_velocity(0.6, target=0.5)) == 1.0


def test_yaw_rate():
    w = jnp.array([0.0, 0.5, -1.0])
    np.testing.assert_allclose(rewards.yaw_rate(w), [1.0, math.exp(-0.75), math.exp(-3.0)], rtol=1e-6)


def test_body_posture_is_sum_of_squares():
    # v_y = 0.2, roll = 0.1, yaw = -0.1: exp(-0.12) + exp(-3 * 0.02); the paper's (roll + yaw)^2
    # would give exp(-0.12) + 1.
    got = rewards.body_posture(0.2, 0.1, -0.1)
    np.testing.assert_allclose(got, math.exp(-0.12) + math.exp(-0.06), rtol=1e-6)
    assert float(rewards.body_posture(0.0, 0.0, 0.0)) == 2.0
    # Broadcasts: batch of 2.
    out = rewards.body_posture(jnp.array([0.0, 1.0]), jnp.array([0.5, 0.0]), 0.0)
    np.testing.assert_allclose(out, [1 + math.exp(-0.75), math.exp(-3) + 1], rtol=1e-6)


def test_stamp_truth_table():
    d = jnp.array([0, 0, 1, 1])
    p = jnp.array([0, 1, 0, 1])
    np.testing.assert_array_equal(rewards.stamp(d, p), [0.0, -1.0, 0.0, 0.0])
    # Booleans and floats work; batch (2, 4) sums to r_f per row.
    d2 = jnp.array([[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    p2 = jnp.array([[True, True, True, True], [True, False, True, False]])
    np.testing.assert_array_equal(rewards.stamp(d2, p2).sum(-1), [-2.0, -2.0])


def test_motion_cosine_threshold_and_zero_velocity():
    delta = 0.1
    v_ref = jnp.array([[1.0, 0.0], [0.0, 0.5], [0.05, 0.0], [3.0, 4.0], [1.0, 0.0]])
    v_rob = jnp.array([[2.0, 0.0], [0.5, 0.5], [1.0, 0.0], [-3.0, -4.0], [0.0, 0.0]])
    # same direction; 45 degrees; below delta; opposite; robot at rest.
    expected = [1.0, math.sqrt(0.5), 0.0, -1.0, 0.0]
    np.testing.assert_allclose(rewards.motion(v_ref, v_rob, delta), expected, rtol=1e-6, atol=1e-7)
    # Exactly at the threshold counts (|v_ref| >= delta).
    np.testing.assert_allclose(rewards.motion(jnp.array([0.0, 0.1]), jnp.array([0.0, 1.0]), 0.1), 1.0)
    # Hand-computed: v_ref (1, 2), v_rob (2, -1) are orthogonal; (1, 1) and (1, 0): cos 45 deg.
    np.testing.assert_allclose(rewards.motion(jnp.array([1.0, 2.0]), jnp.array([2.0, -1.0]), 0.1), 0.0, atol=1e-7)
    np.testing.assert_allclose(rewards.motion(jnp.array([1.0, 1.0]), jnp.array([1.0, 0.0]), 0.1), 1 / math.sqrt(2))


def test_motion_gradient_finite_at_zero_robot_velocity():
    g = jax.grad(lambda v: rewards.motion(jnp.array([1.0, 0.0]), v, 0.1))(jnp.zeros(2))
    assert bool(jnp.all(jnp.isfinite(g)))
    g2 = jax.grad(lambda v: rewards.motion(jnp.array([1.0, 0.0]), v, 0.1))(jnp.array([0.0, 1.0]))
    # d/dv_x of v_x / |v| at (0, 1) is 1.
    np.testing.assert_allclose(g2, [1.0, 0.0], atol=1e-6)


def test_angle():
    np.testing.assert_allclose(rewards.angle(0.5, 0.1), math.exp(-5 * 0.16), rtol=1e-6)
    np.testing.assert_allclose(rewards.angle(jnp.array([0.0, -1.0]), jnp.array([0.0, 1.0])), [1.0, math.exp(-20)], rtol=1e-5)


def test_consistency_measures():
    d = jnp.array([[1, 0, 1, 0], [1, 1, 1, 1]])
    p = jnp.array([[1, 1, 1, 0], [0, 0, 0, 0]])
    np.testing.assert_allclose(rewards.stamp_consistency(d, p), [0.75, 0.0])
    v_ref = jnp.array([[1.0, 0.0], [0.0, 1.0], [0.01, 0.0], [1.0, 0.0]])
    v_rob = jnp.array([[1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    mean, count = rewards.movement_consistency(v_ref, v_rob, 0.1)
    # active feet 0, 1, 3 with cosines 1, -1, 0.
    assert float(count) == 3.0
    np.testing.assert_allclose(mean, 0.0, atol=1e-7)
    mean0, count0 = rewards.movement_consistency(jnp.zeros((4, 2)), v_rob, 0.1)
    assert float(count0) == 0.0 and float(mean0) == 0.0


@pytest.mark.parametrize("fn,args", [
    (rewards.lin_velocity, (jnp.linspace(-1, 1, 6),)),
    (rewards.yaw_rate, (jnp.linspace(-1, 1, 6),)),
    (rewards.angle, (jnp.linspace(-1, 1, 6), jnp.zeros(6))),
])
def test_vmap_equals_loop(fn, args):
    batched = jax.vmap(fn)(*args)
    looped = jnp.stack([fn(*(a[i] for a in args)) for i in range(args[0].shape[0])])
    np.testing.assert_allclose(batched, looped, rtol=1e-6)
