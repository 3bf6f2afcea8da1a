"""The A1 MJCF scenes: structure against docs/model.md ("The A1's numbers"), contact setup, standing under PD
control in MuJoCo and MJX, the full-collision variant, and the terrain steps.

Two MJX compiles (flat standing, steps); everything else runs in the MuJoCo C engine.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from vian_jax.sim.robot import constants as c
from vian_jax.sim.robot.kinematics import feet_fk
from vian_jax.sim.robot.model import (
    feet_terrain_distance,
    load_mjx,
    load_model,
    set_steps,
    step_geom_ids,
    step_geometry,
    steps_spec,
)

STAND_STEPS = int(round(5.0 / c.SIM_DT))  # 5 s


def _id(m, obj, name):
    i = mujoco.mj_name2id(m, obj, name)
    assert i >= 0, f"{name!r} missing from the model"
    return i


def _roll_pitch(quat: np.ndarray) -> tuple[float, float]:
    w, x, y, z = quat
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    return float(roll), float(pitch)


def _contact_of(dx):
    """MJX contacts (moved to ``data._impl`` in recent MJX)."""
    return getattr(dx, "_impl", dx).contact


def _feet_ids(m):
    return np.array([_id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in c.FEET_GEOMS])


def _sites(m):
    return np.array([_id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in c.FEET_SITES])


def _candidate_pairs(m) -> set[tuple[str, str]]:
    """Geom pairs the contype/conaffinity masks let collide (different bodies, parent-child filtered)."""
    pairs = set()
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            if b1 == b2:
                continue
            if b1 != 0 and b2 != 0 and (m.body_parentid[b1] == b2 or m.body_parentid[b2] == b1):
                continue
            if (m.geom_contype[g1] & m.geom_conaffinity[g2]) | (m.geom_contype[g2] & m.geom_conaffinity[g1]):
                names = sorted((mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (g1, g2)))
                pairs.add(tuple(names))
    return pairs


def _stand_mujoco(m, n_steps=STAND_STEPS, qpos=None):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, _id(m, mujoco.mjtObj.mjOBJ_KEY, c.HOME_KEYFRAME))
    if qpos is not None:
        d.qpos[:] = qpos
    mujoco.mj_step(m, d, nstep=n_steps)
    return d


def _assert_stood(qpos, foot_z, base_z=0.0):
    assert np.isfinite(qpos).all()
    assert abs(qpos[2] - base_z - c.NOMINAL_HEIGHT) < 0.03, qpos[2]
    assert np.abs(qpos[:2]).max() < 0.02, qpos[:2]
    roll, pitch = _roll_pitch(qpos[3:7])
    assert abs(roll) < 0.05 and abs(pitch) < 0.05, (roll, pitch)
    np.testing.assert_allclose(foot_z, base_z + c.FOOT_RADIUS, atol=0.002)


# --- structure -----------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["flat", "full", "steps"])
def test_scenes_compile_in_mujoco_and_mjx(variant):
    m = load_model(variant)
    assert (m.nq, m.nv, m.nu) == (19, 18, 12)
    assert m.opt.timestep == c.SIM_DT
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    if variant != "full":
        assert (m.opt.iterations, m.opt.ls_iterations) == (1, 5)
    mjx.put_model(m)  # the full variant is meant for the C engine, but MJX accepts it too
    assert np.all(np.isin(m.geom_type, [mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE,
                                        mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CAPSULE,
                                        mujoco.mjtGeom.mjGEOM_CYLINDER]))


def test_load_mjx_and_bad_arguments():
    mj_model, mjx_model = load_mjx("flat")
    assert mjx_model.nu == mj_model.nu == 12
    with pytest.raises(ValueError, match="variant must be one of"):
        load_model("rough")
    with pytest.raises(ValueError, match="num_steps applies to variant 'steps' only"):
        load_model("flat", num_steps=3)
    assert len(step_geom_ids(load_model("steps", num_steps=3))) == 3


def test_total_mass():
    m = load_model("flat")
    assert m.body_mass.sum() == pytest.approx(12.45, abs=0.05)
    assert m.body_mass.sum() == pytest.approx(c.TOTAL_MASS, abs=1e-9)
    trunk = _id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    assert m.body_mass[trunk] == pytest.approx(4.713)
    for leg in c.LEG_NAMES:
        for part, mass in (("hip", 0.696), ("thigh", 1.013), ("calf", 0.226)):
            assert m.body_mass[_id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_{part}")] == pytest.approx(mass)


def test_trunk_full_inertia():
    m = load_model("flat")
    trunk = _id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[trunk])
    rot = rot.reshape(3, 3)
    inertia = rot @ np.diag(m.body_inertia[trunk]) @ rot.T
    expected = np.array(
        [[0.0158533, -3.66e-5, -6.11e-5], [-3.66e-5, 0.0377999, -2.75e-5], [-6.11e-5, -2.75e-5, 0.0456542]]
    )
    np.testing.assert_allclose(inertia, expected, atol=1e-9)
    np.testing.assert_allclose(m.body_ipos[trunk], [0, 0.0041, -0.0005])


def test_geometry_matches_constants():
    m = load_model("flat")
    for i, leg in enumerate(c.LEG_NAMES):
        hip = _id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_hip")
        thigh = _id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_thigh")
        calf = _id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_calf")
        np.testing.assert_allclose(m.body_pos[hip], c.HIP_OFFSETS[i])
        np.testing.assert_allclose(m.body_pos[thigh], c.THIGH_OFFSET[i])
        # leg lengths from body positions: thigh joint -> knee and knee -> foot centre, both 0.2 m
        assert np.linalg.norm(m.body_pos[calf]) == pytest.approx(c.L_THIGH) == pytest.approx(0.2)
        foot = _id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
        site = _id(m, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot_site")
        assert m.geom_bodyid[foot] == calf and m.site_bodyid[site] == calf
        np.testing.assert_allclose(m.geom_pos[foot], [0, 0, -0.2])
        np.testing.assert_allclose(m.site_pos[site], [0, 0, -0.2])
        assert np.linalg.norm(m.geom_pos[foot]) == pytest.approx(c.L_CALF)
        assert m.geom_type[foot] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[foot, 0] == pytest.approx(c.FOOT_RADIUS)
        assert m.geom_friction[foot, 0] == pytest.approx(c.FOOT_FRICTION)


def test_joints_actuators_and_sensors_match_constants():
    m = load_model("flat")
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, m.njnt)]
    assert tuple(names) == c.JOINT_NAMES
    assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, 0) == c.ROOT_JOINT
    axes = np.tile([[1, 0, 0], [0, 1, 0], [0, 1, 0]], (4, 1))
    np.testing.assert_allclose(m.jnt_axis[1:], axes)
    np.testing.assert_allclose(m.jnt_range[1:, 0], c.JOINT_LOWER)
    np.testing.assert_allclose(m.jnt_range[1:, 1], c.JOINT_UPPER)
    np.testing.assert_allclose(m.dof_damping[6:], c.KD)
    np.testing.assert_allclose(m.dof_armature[6:], c.ARMATURE)
    np.testing.assert_allclose(m.dof_frictionloss[6:], c.FRICTIONLOSS)
    assert np.all(m.dof_damping[:6] == 0)

    acts = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(m.nu)]
    assert tuple(acts) == c.ACTUATOR_NAMES
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], np.arange(1, 13))
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], c.KP)
    np.testing.assert_allclose(m.actuator_biasprm[:, :3], np.tile([0.0, -c.KP, 0.0], (12, 1)))
    np.testing.assert_allclose(m.actuator_forcerange, np.tile([-c.TORQUE_LIMIT, c.TORQUE_LIMIT], (12, 1)))
    assert m.actuator_forcelimited.all() and m.actuator_ctrllimited.all()
    np.testing.assert_allclose(m.actuator_ctrlrange, m.jnt_range[1:])

    for s in (c.ORIENTATION_SENSOR, c.GYRO_SENSOR, c.ACCELEROMETER_SENSOR, c.LOCAL_LINVEL_SENSOR,
              c.GLOBAL_LINVEL_SENSOR, c.GLOBAL_ANGVEL_SENSOR, *c.FEET_POS_SENSORS):
        _id(m, mujoco.mjtObj.mjOBJ_SENSOR, s)
    imu = _id(m, mujoco.mjtObj.mjOBJ_SITE, c.IMU_SITE)
    assert m.site_bodyid[imu] == _id(m, mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)
    assert c.CTRL_DT == pytest.approx(c.N_SUBSTEPS * m.opt.timestep) == pytest.approx(0.02)


def test_flat_and_full_share_the_robot():
    flat, full = load_model("flat"), load_model("full")
    for field in ("body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_iquat",
                  "jnt_range", "jnt_axis", "dof_damping", "dof_armature", "dof_frictionloss",
                  "actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "geom_size", "geom_pos"):
        np.testing.assert_array_equal(getattr(flat, field), getattr(full, field), err_msg=field)
    assert full.opt.iterations > flat.opt.iterations


@pytest.mark.parametrize("variant", ["flat", "full", "steps"])
def test_home_keyframe_is_nominal_pose(variant):
    m = load_model(variant)
    key = _id(m, mujoco.mjtObj.mjOBJ_KEY, c.HOME_KEYFRAME)
    np.testing.assert_allclose(m.key_qpos[key], [0, 0, c.NOMINAL_HEIGHT, 1, 0, 0, 0, *c.NOMINAL_JOINTS])
    np.testing.assert_allclose(m.key_ctrl[key], c.NOMINAL_JOINTS)
    # the keyframe puts the feet exactly on the floor
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, key)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site_xpos[_sites(m), 2], c.FOOT_RADIUS, atol=1e-6)


# --- contacts --------------------------------------------------------------------------------------


def test_flat_scene_lets_only_feet_touch_the_floor():
    m = load_model("flat")
    assert _candidate_pairs(m) == {tuple(sorted((c.FLOOR_GEOM, f))) for f in c.FEET_GEOMS}
    floor = _id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
    assert (m.geom_contype[floor], m.geom_conaffinity[floor]) == (1, 0)
    assert m.geom_priority[floor] == 1 and m.geom_condim[floor] == 3
    feet = _feet_ids(m)
    others = np.setdiff1d(np.arange(m.ngeom), np.append(feet, floor))
    assert np.all(m.geom_contype[others] == 0) and np.all(m.geom_conaffinity[others] == 0)
    assert np.all(m.geom_group[others] == 2)  # visual-only shapes
    # MJX allocates exactly the four foot-floor contacts
    assert _contact_of(mjx.make_data(m)).dist.shape == (4,)


def test_steps_scene_lets_feet_touch_floor_and_steps():
    m = load_model("steps")
    terrain = (c.FLOOR_GEOM, *c.STEP_GEOMS)
    assert _candidate_pairs(m) == {tuple(sorted((t, f))) for t in terrain for f in c.FEET_GEOMS}
    ids = step_geom_ids(m)
    assert len(ids) == c.NUM_STEPS
    assert np.all(m.geom_contype[ids] == 1) and np.all(m.geom_conaffinity[ids] == 0)
    assert np.all(m.geom_priority[ids] == 1) and np.all(m.geom_type[ids] == mujoco.mjtGeom.mjGEOM_BOX)


def test_full_scene_collides_body_shapes_with_the_floor_only():
    pairs = _candidate_pairs(load_model("full"))
    assert all(c.FLOOR_GEOM in p for p in pairs)  # no robot self-collision
    touching = {g for p in pairs for g in p} - {c.FLOOR_GEOM}
    assert {c.TRUNK_GEOM, *c.FEET_GEOMS} <= touching
    assert len(touching) == 1 + 4 * 4  # trunk + per leg hip, thigh, calf, foot


# --- standing --------------------------------------------------------------------------------------


@pytest.mark.parametrize("sim_dt", [c.SIM_DT, 0.004])  # 0.004 (5 substeps): the default before commit 8e3d1b0, still an option
def test_stands_in_mujoco_flat_and_full(sim_dt):
    for variant in ("flat", "full"):
        m = load_model(variant)
        m.opt.timestep = sim_dt
        d = _stand_mujoco(m, n_steps=int(round(STAND_STEPS * c.SIM_DT / sim_dt)))
        _assert_stood(d.qpos, d.site_xpos[_sites(m), 2])
        touching = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in d.contact.geom[: d.ncon].ravel()}
        assert touching == {c.FLOOR_GEOM, *c.FEET_GEOMS}, (variant, touching)


def test_stands_in_mjx_like_mujoco():
    m, mx = load_mjx("flat")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, _id(m, mujoco.mjtObj.mjOBJ_KEY, c.HOME_KEYFRAME))
    dx = mjx.put_data(m, d)
    sites = jnp.asarray(_sites(m))

    @jax.jit
    def rollout(dx):
        def body(dx, _):
            dx = mjx.step(mx, dx)
            return dx, dx.qpos[:2]

        return jax.lax.scan(body, dx, None, length=STAND_STEPS)

    dx, xy = rollout(dx)
    qpos = np.asarray(dx.qpos)
    _assert_stood(qpos, np.asarray(dx.site_xpos[sites, 2]))
    assert np.abs(np.asarray(xy)).max() < 0.02  # no drift at any time, not only at the end
    d_ref = _stand_mujoco(m)
    np.testing.assert_allclose(qpos[:3], d_ref.qpos[:3], atol=1e-3)
    np.testing.assert_allclose(qpos[7:], d_ref.qpos[7:], atol=5e-3)
    # on the flat floor the contact distance is the foot height above the floor minus the radius
    dist = feet_terrain_distance(_contact_of(dx).geom, _contact_of(dx).dist, _feet_ids(m))
    np.testing.assert_allclose(np.asarray(dist), np.asarray(dx.site_xpos[sites, 2]) - c.FOOT_RADIUS, atol=1e-5)
    assert np.all(np.asarray(dist) < 0.002)


def test_full_model_upside_down_lands_on_the_trunk():
    m = load_model("full")
    qpos = np.concatenate([[0, 0, 0.3, 0, 1, 0, 0], c.NOMINAL_JOINTS])  # rolled by pi
    d = _stand_mujoco(m, n_steps=500, qpos=qpos)
    trunk_geom = _id(m, mujoco.mjtObj.mjOBJ_GEOM, c.TRUNK_GEOM)
    assert trunk_geom in d.contact.geom[: d.ncon]
    assert d.qpos[2] == pytest.approx(0.057, abs=0.005)  # resting on the box's top face
    # the MJX model has no trunk collision: the same drop sinks through the floor
    m_flat = load_model("flat")
    d_flat = _stand_mujoco(m_flat, n_steps=500, qpos=qpos)
    assert d_flat.qpos[2] < 0.0


# --- terrain steps -----------------------------------------------------------------------------------


def test_step_geometry_by_hand_and_under_vmap():
    pos, size = step_geometry(jnp.array([0.02, 0.06]), jnp.array([0.2, 0.18]), 1.0)
    # step 0 spans x 1.0..1.2, gap 0.2, step 1 spans 1.4..1.58
    np.testing.assert_allclose(np.asarray(pos), [[1.1, 0, 0.01], [1.49, 0, 0.03]], atol=1e-6)
    np.testing.assert_allclose(np.asarray(size), [[0.1, 1.5, 0.01], [0.09, 1.5, 0.03]], atol=1e-6)
    pos, _ = step_geometry(jnp.array([0.02, 0.06]), jnp.array([0.2, 0.18]), 1.0, gaps=jnp.array([0.0, 0.0]))
    np.testing.assert_allclose(np.asarray(pos[:, 0]), [1.1, 1.29], atol=1e-6)

    rng = np.random.default_rng(0)
    h = rng.uniform(*c.STEP_HEIGHT_RANGE, size=(8, c.NUM_STEPS))
    w = rng.uniform(*c.STEP_WIDTH_RANGE, size=(8, c.NUM_STEPS))
    x0 = rng.uniform(0.4, 0.6, size=8)
    pos_v, size_v = jax.jit(jax.vmap(step_geometry))(h, w, x0)
    for i in range(8):
        p, s = step_geometry(h[i], w[i], x0[i])
        np.testing.assert_allclose(np.asarray(pos_v[i]), np.asarray(p), atol=1e-6)
        np.testing.assert_allclose(np.asarray(size_v[i]), np.asarray(s), atol=1e-6)
    # every step sits on the floor and they do not overlap
    np.testing.assert_allclose(np.asarray(pos_v[..., 2] - size_v[..., 2]), 0.0, atol=1e-7)
    far_edge = pos_v[..., 0] + size_v[..., 0]
    near_edge = pos_v[..., 0] - size_v[..., 0]
    assert np.all(np.asarray(near_edge[:, 1:] > far_edge[:, :-1]))


def test_steps_file_matches_generator():
    from_file, generated = load_model("steps"), steps_spec().compile()
    ids_f, ids_g = step_geom_ids(from_file), step_geom_ids(generated)
    np.testing.assert_allclose(from_file.geom_pos[ids_f], generated.geom_pos[ids_g])
    np.testing.assert_allclose(from_file.geom_size[ids_f], generated.geom_size[ids_g])
    for field in ("geom_contype", "geom_conaffinity", "geom_priority", "geom_condim", "geom_friction"):
        np.testing.assert_array_equal(getattr(from_file, field)[ids_f], getattr(generated, field)[ids_g])
    pos, size = step_geometry(
        np.full(c.NUM_STEPS, c.STEP_DEFAULT_HEIGHT), np.full(c.NUM_STEPS, c.STEP_DEFAULT_WIDTH),
        c.STEP_DEFAULT_START_X,
    )
    np.testing.assert_allclose(from_file.geom_pos[ids_f], np.asarray(pos), atol=1e-6)
    np.testing.assert_allclose(from_file.geom_size[ids_f], np.asarray(size), atol=1e-6)


def test_stands_on_top_of_a_wide_step_in_mujoco():
    m = load_model("steps")
    h = 0.05
    heights, widths = np.full(c.NUM_STEPS, h), np.full(c.NUM_STEPS, 0.2)
    widths[0] = 0.6  # step_0 spans x -0.3..0.3: all four feet on it
    set_steps(m, heights, widths, start_x=-0.3)
    qpos = m.key_qpos[0].copy()
    qpos[2] += h + 0.005
    d = _stand_mujoco(m, qpos=qpos)
    _assert_stood(d.qpos, d.site_xpos[_sites(m), 2], base_z=h)
    flat = _stand_mujoco(load_model("flat"))
    assert d.qpos[2] - flat.qpos[2] == pytest.approx(h, abs=1e-3)


# front feet on step_0 (x 0.08..0.30), rear feet on the floor: the randomizer's write path in MJX
_FRONT_STEP_H, _FRONT_STEP_W, _FRONT_START = 0.05, 0.22, 0.08


def _front_on_step_qpos(m):
    qpos = m.key_qpos[0].copy()
    qpos[2] += _FRONT_STEP_H / 2 + 0.005
    pitch = -np.arctan2(_FRONT_STEP_H, 2 * c.HIP_OFFSETS[0, 0])  # nose up
    qpos[3:7] = [np.cos(pitch / 2), 0, np.sin(pitch / 2), 0]
    return qpos


def test_front_feet_rest_on_a_step_in_mjx_like_mujoco():
    m, mx = load_mjx("steps")
    ids = step_geom_ids(m)
    heights = np.full(c.NUM_STEPS, _FRONT_STEP_H)
    widths = np.full(c.NUM_STEPS, _FRONT_STEP_W)
    pos, size = step_geometry(jnp.asarray(heights), jnp.asarray(widths), _FRONT_START)
    # per-environment write, as the domain randomizer does it
    mx = mx.replace(geom_pos=mx.geom_pos.at[ids].set(pos), geom_size=mx.geom_size.at[ids].set(size))
    qpos = _front_on_step_qpos(m)

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:] = qpos
    dx = mjx.put_data(m, d)
    dx = jax.jit(lambda dx: jax.lax.scan(lambda s, _: (mjx.step(mx, s), None), dx, None, length=500)[0])(dx)

    set_steps(m, heights, widths, _FRONT_START)
    d_ref = _stand_mujoco(m, n_steps=500, qpos=qpos)

    sites = _sites(m)
    foot_z = np.asarray(dx.site_xpos[sites, 2])
    expected = np.array([_FRONT_STEP_H, _FRONT_STEP_H, 0.0, 0.0]) + c.FOOT_RADIUS
    np.testing.assert_allclose(foot_z, expected, atol=0.002)
    np.testing.assert_allclose(d_ref.site_xpos[sites, 2], expected, atol=0.002)
    np.testing.assert_allclose(np.asarray(dx.qpos[:3]), d_ref.qpos[:3], atol=2e-3)
    # contact distance says "on the ground" for all four feet; foot height above the floor does not
    con = _contact_of(dx)
    dist = np.asarray(feet_terrain_distance(con.geom, con.dist, _feet_ids(m)))
    assert np.all(dist < 0.002), dist
    assert np.all(foot_z[:2] - c.FOOT_RADIUS > 0.04)
    # and the trunk-frame FK of the settled joints agrees with the simulated feet
    trunk_rot = np.asarray(dx.xmat[1])
    p_fk = np.asarray(feet_fk(dx.qpos[7:]))
    np.testing.assert_allclose(p_fk @ trunk_rot.T + np.asarray(dx.xpos[1]), np.asarray(dx.site_xpos[sites]), atol=1e-5)


def test_set_steps_matches_a_freshly_compiled_scene():
    # resizing in place must leave the C engine's collision data as a compile would (bvh included)
    fresh = steps_spec(height=0.05, width=0.6, start_x=-0.3).compile()
    edited = load_model("steps")
    set_steps(edited, np.full(c.NUM_STEPS, 0.05), np.full(c.NUM_STEPS, 0.6), -0.3)
    for field in ("geom_pos", "geom_size", "geom_rbound", "geom_aabb", "bvh_aabb"):
        np.testing.assert_allclose(getattr(edited, field), getattr(fresh, field), atol=1e-7, err_msg=field)
    with pytest.raises(ValueError, match="model has 10 step geoms, got 2 heights"):
        set_steps(edited, np.full(2, 0.05), np.full(2, 0.2), 0.0)
