"""Analytic A1 leg kinematics against hand-computed poses, its own inverse, and MuJoCo's model.

JAX runs in float32 here (the default): FK(IK(p)) = p holds to 1e-6 m (measured worst case about
1.5e-7 m over 40,000 reachable targets); FK agrees with MuJoCo's float64 site positions to 1e-6 m.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vian_jax.sim.robot import constants as c
from vian_jax.sim.robot.kinematics import feet_fk, feet_ik, leg_fk, leg_ik
from vian_jax.sim.robot.model import load_model

LEGS = jnp.arange(4)


def _sample_reachable_q(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4, 3) joint angles in range whose foot lies below the hip in the leg plane."""
    q = rng.uniform(c.JOINT_LOWER[:3], c.JOINT_UPPER[:3], size=(4 * n, 4, 3))
    zp = -c.L_THIGH * np.cos(q[..., 1]) - c.L_CALF * np.cos(q[..., 1] + q[..., 2])
    keep = np.all(zp < -0.01, axis=-1)
    return q[keep][:n].astype(np.float32)


def test_fk_nominal_pose_by_hand():
    # (0, 0.9, -1.8): thigh and calf symmetric about the vertical, foot right below the thigh joint.
    p = np.asarray(feet_fk(jnp.asarray(c.NOMINAL_JOINTS)))
    depth = 2 * 0.2 * np.cos(0.9)  # 0.248644
    expected = np.array(
        [
            [0.183, -0.047 - 0.08505, -depth],
            [0.183, 0.047 + 0.08505, -depth],
            [-0.183, -0.047 - 0.08505, -depth],
            [-0.183, 0.047 + 0.08505, -depth],
        ]
    )
    np.testing.assert_allclose(p, expected, atol=1e-6)
    assert c.NOMINAL_HEIGHT == pytest.approx(depth + c.FOOT_RADIUS, abs=1e-6)


def test_fk_by_hand_abduction_and_straight_leg():
    # FL leg, knee nearly straight is out of range, so use hip 0, knee -pi/2, abduction 0.3 by hand:
    # planar foot (x, z) = (-0.2 sin(-pi/2), -0.2 - 0.2 cos(-pi/2)) = (0.2, -0.2); leg-plane y = +0.08505;
    # Rx(0.3): y = 0.08505 cos0.3 + 0.2 sin0.3, z = 0.08505 sin0.3 - 0.2 cos0.3.
    q = jnp.array([0.3, 0.0, -np.pi / 2])
    p = np.asarray(leg_fk(q, 1))
    s, co = np.sin(0.3), np.cos(0.3)
    expected = np.array([0.183 + 0.2, 0.047 + 0.08505 * co + 0.2 * s, 0.08505 * s - 0.2 * co])
    np.testing.assert_allclose(p, expected, atol=1e-6)


def test_ik_inverts_fk_on_reachable_workspace():
    q = _sample_reachable_q(np.random.default_rng(0), 10_000)
    p = jax.jit(lambda q: leg_fk(q, LEGS))(q)
    q_ik, clipped = jax.jit(lambda p: leg_ik(p, LEGS))(p)
    assert not np.asarray(clipped).any()
    np.testing.assert_allclose(np.asarray(leg_fk(q_ik, LEGS)), np.asarray(p), atol=1e-6)
    # the solution is unique there (knee backwards, foot below the hip): the angles come back too
    np.testing.assert_allclose(np.asarray(q_ik), q, atol=2e-3)


def test_fk_matches_mujoco_sites_for_all_legs():
    m = load_model("flat")
    d = mujoco.MjData(m)
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in c.FEET_SITES]
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.uniform(c.JOINT_LOWER, c.JOINT_UPPER)
        quat = rng.normal(size=4)
        d.qpos[:3] = rng.normal(size=3)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[7:] = q
        mujoco.mj_kinematics(m, d)
        rot = d.xmat[trunk].reshape(3, 3)
        p_mj = (d.site_xpos[sites] - d.xpos[trunk]) @ rot  # rot.T @ (site - trunk) per row
        np.testing.assert_allclose(np.asarray(feet_fk(q)), p_mj, atol=1e-6)


def test_ik_recovers_mujoco_joint_angles():
    m = load_model("flat")
    d = mujoco.MjData(m)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in c.FEET_SITES]
    q = _sample_reachable_q(np.random.default_rng(2), 20).astype(np.float64)
    for qi in q:
        mujoco.mj_resetData(m, d)
        d.qpos[2] = 1.0
        d.qpos[7:] = qi.reshape(12)
        mujoco.mj_kinematics(m, d)
        p_mj = d.site_xpos[sites] - d.xpos[1]  # trunk unrotated
        q12, clipped = feet_ik(p_mj)
        assert not np.asarray(clipped).any()
        np.testing.assert_allclose(np.asarray(q12), qi.reshape(12), atol=2e-3)


@pytest.mark.parametrize(
    "target",
    [
        (0.0, 0.0, -10.0),  # far below: beyond the longest leg
        (5.0, 3.0, 1.0),  # far away in every direction
        (0.0, 0.0, 0.0),  # at the trunk origin, inside the hip offset band
        (0.0, 0.0, -0.05),  # too close to the thigh joint for the knee's range
        (0.0, 0.0, 0.3),  # straight above the hip
    ],
)
def test_outside_targets_are_clipped_and_finite(target):
    p = jnp.broadcast_to(jnp.asarray(target) + jnp.asarray(c.HIP_OFFSETS), (4, 3))
    q12, clipped = feet_ik(p)
    q12 = np.asarray(q12)
    assert np.asarray(clipped).all()
    assert np.isfinite(q12).all()
    assert (q12 >= c.JOINT_LOWER - 1e-6).all() and (q12 <= c.JOINT_UPPER + 1e-6).all()
    grad = jax.jit(jax.grad(lambda p: jnp.sum(feet_fk(feet_ik(p)[0]) ** 2) + jnp.sum(feet_ik(p)[0])))(p)
    assert np.isfinite(np.asarray(grad)).all()


def test_far_target_below_projects_to_full_reach():
    # straight below each thigh joint, 1 m down: the foot ends up straight below at the longest
    # leg the knee range allows (knee at its upper limit -0.916298).
    below = jnp.asarray(c.HIP_OFFSETS + c.THIGH_OFFSET) + jnp.array([0.0, 0.0, -1.0])
    q12, clipped = feet_ik(below)
    assert np.asarray(clipped).all()
    p = np.asarray(feet_fk(q12))
    reach = 2 * 0.2 * np.cos(0.916298 / 2)
    np.testing.assert_allclose(p, np.asarray(below) * [1, 1, 0] + [0, 0, -reach], atol=1e-5)
    np.testing.assert_allclose(np.asarray(q12).reshape(4, 3)[:, 2], c.JOINT_UPPER[2], atol=1e-6)


def test_gradients_finite_on_reachable_and_singular_targets():
    q = _sample_reachable_q(np.random.default_rng(3), 256)
    p = leg_fk(q, LEGS)
    # include exact singularities: on the abduction axis band and at the thigh joint
    p = p.at[0, 0].set(jnp.asarray(c.HIP_OFFSETS[0] + c.THIGH_OFFSET[0]))
    p = p.at[1, 1].set(jnp.asarray(c.HIP_OFFSETS[1]))
    jac = jax.jit(jax.vmap(jax.jacfwd(lambda p: leg_ik(p, LEGS)[0])))(p)
    assert np.isfinite(np.asarray(jac)).all()
    g = jax.jit(jax.grad(lambda p: jnp.sum(leg_ik(p, LEGS)[0])))(p)
    assert np.isfinite(np.asarray(g)).all()


def test_vmap_and_jit_equal_a_loop():
    rng = np.random.default_rng(4)
    q = rng.uniform(c.JOINT_LOWER, c.JOINT_UPPER, size=(32, 12)).astype(np.float32)
    p_vmap = jax.jit(jax.vmap(feet_fk))(q)
    p_loop = np.stack([np.asarray(feet_fk(qi)) for qi in q])
    np.testing.assert_allclose(np.asarray(p_vmap), p_loop, atol=1e-7)
    p_batch = np.asarray(feet_fk(q))  # leading batch dimension without vmap
    np.testing.assert_allclose(p_batch, p_loop, atol=1e-7)

    targets = p_loop + rng.normal(scale=0.05, size=p_loop.shape).astype(np.float32)
    q_vmap, c_vmap = jax.jit(jax.vmap(feet_ik))(targets)
    loop = [feet_ik(t) for t in targets]
    np.testing.assert_allclose(np.asarray(q_vmap), np.stack([np.asarray(a) for a, _ in loop]), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(c_vmap), np.stack([np.asarray(b) for _, b in loop]))

    # one leg at a time with a traced leg index
    legs = jnp.asarray(rng.integers(0, 4, size=32))
    p1 = jax.jit(jax.vmap(leg_fk))(q[:, :3], legs)
    p1_loop = np.stack([np.asarray(leg_fk(q[i, :3], int(legs[i]))) for i in range(32)])
    np.testing.assert_allclose(np.asarray(p1), p1_loop, atol=1e-7)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match=r"p43 must have shape \(\.\.\., 4, 3\)"):
        feet_ik(jnp.zeros((3, 3)))
    with pytest.raises(TypeError, match="leg must be an integer index"):
        leg_fk(jnp.zeros(3), 1.0)
