"""Domain randomization: sampled values inside the paper's ranges, and reaching the MJX physics."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import shared_envs
from mujoco import mjx

from vian_jax import tasks
from vian_jax.sim import randomize
from vian_jax.sim.envs.base import latency_lags
from vian_jax.tasks.gait.env import GaitConfig, GaitEnv
from vian_jax.sim.randomize import domain_randomize, RandomizationConfig
from vian_jax.sim.robot import constants as c
from vian_jax.sim.robot.model import load_model, step_geometry

N = 64


@pytest.fixture(scope="module")
def steps_model():
    mj = load_model("steps")
    return mj, mjx.put_model(mj)


@pytest.fixture(scope="module")
def sampled(steps_model):
    _, mx = steps_model
    cfg = RandomizationConfig(terrain_steps=True)
    out, axes = domain_randomize(mx, jax.random.split(jax.random.PRNGKey(0), N), cfg)
    return mx, out, axes


def _array_fields(mx):
    return [f.name for f in dataclasses.fields(mx) if isinstance(getattr(mx, f.name), jax.Array)]


def _is_axis0(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value == 0


def _ratio(new, old):
    return np.asarray(new) / np.asarray(old)


def test_model_rows_in_range(sampled):
    mx, out, _ = sampled
    bodies = randomize.robot_body_ids(mx)
    trunk = mujoco.mj_name2id(load_model("flat"), mujoco.mjtObj.mjOBJ_BODY, "trunk")
    assert bodies.size == 13 and trunk in bodies
    mass = _ratio(out.body_mass[:, bodies], mx.body_mass[bodies])
    assert mass.shape == (N, 13) and mass.min() >= 0.8 - 1e-6 and mass.max() <= 1.2 + 1e-6 and mass.std() > 0.05
    np.testing.assert_array_equal(out.body_mass[:, 0], np.zeros(N))  # world body untouched
    inertia = _ratio(out.body_inertia[:, bodies], mx.body_inertia[bodies])
    assert inertia.min() >= 0.5 - 1e-6 and inertia.max() <= 1.5 + 1e-6
    np.testing.assert_allclose(inertia[..., 0], inertia[..., 2], rtol=1e-5)  # one factor per body
    strength = _ratio(out.actuator_gainprm[:, :, 0], mx.actuator_gainprm[:, 0])
    assert strength.shape == (N, 12) and strength.min() >= 0.8 - 1e-6 and strength.max() <= 1.2 + 1e-6
    np.testing.assert_allclose(-np.asarray(out.actuator_biasprm[:, :, 1]), np.asarray(out.actuator_gainprm[:, :, 0]), rtol=1e-6)
    limit = _ratio(out.actuator_forcerange[:, :, 1], mx.actuator_forcerange[:, 1]) / strength
    volts = limit * 16.8
    assert volts.min() >= 14.0 - 1e-3 and volts.max() <= 16.8 + 1e-3
    np.testing.assert_allclose(volts, volts[:, :1].repeat(12, axis=1), rtol=1e-5)  # one battery per env
    dofs = randomize.actuated_dof_ids(mx)
    np.testing.assert_array_equal(dofs, np.arange(6, 18))
    damping = np.asarray(out.dof_damping[:, dofs] - mx.dof_damping[dofs])
    assert damping.min() >= -1e-7 and damping.max() <= 0.05 + 1e-6
    np.testing.assert_array_equal(out.dof_damping[:, :6], np.broadcast_to(mx.dof_damping[:6], (N, 6)))
    frictionloss = np.asarray(out.dof_frictionloss[:, dofs] - mx.dof_frictionloss[dofs])
    assert frictionloss.min() >= -1e-7 and frictionloss.max() <= 0.05 + 1e-6
    mu = np.asarray(out.geom_friction[:, :, 0])
    assert mu.min() >= 0.5 and mu.max() <= 1.25
    np.testing.assert_array_equal(mu, mu[:, :1].repeat(mu.shape[1], axis=1))  # floor, steps and feet alike
    com = np.asarray(out.body_ipos[:, trunk] - mx.body_ipos[trunk])
    assert np.abs(com).max() <= 0.05 + 1e-6 and com.std() > 0.01
    others = np.array([b for b in range(mx.nbody) if b != trunk])
    np.testing.assert_array_equal(out.body_ipos[:, others], np.broadcast_to(mx.body_ipos[others], (N, len(others), 3)))


def test_terrain_steps_rows(sampled):
    mx, out, _ = sampled
    steps = randomize.step_geom_ids(mx)
    assert steps.size == c.NUM_STEPS
    size = np.asarray(out.geom_size[:, steps])
    heights, widths = 2 * size[..., 2], 2 * size[..., 0]
    assert heights.min() >= 0.02 - 1e-6 and heights.max() <= 0.06 + 1e-6
    assert widths.min() >= 0.18 - 1e-6 and widths.max() <= 0.23 + 1e-6
    start = float(mx.geom_pos[steps[0], 0] - mx.geom_size[steps[0], 0])
    pos, sz = step_geometry(heights[3], widths[3], start)
    np.testing.assert_allclose(out.geom_pos[3, steps], pos, atol=1e-6)
    np.testing.assert_allclose(out.geom_rbound[3, steps], np.linalg.norm(sz, axis=-1), rtol=1e-6)
    assert np.all(np.asarray(out.geom_pos[:, steps, 2]) == pytest.approx(heights / 2))  # standing on the floor


def test_in_axes_and_switches(steps_model, sampled):
    mx, out, axes = sampled
    batched = {"body_mass", "body_inertia", "actuator_gainprm", "actuator_biasprm", "actuator_forcerange",
               "dof_damping", "dof_frictionloss", "geom_friction", "body_ipos", "geom_pos", "geom_size",
               "geom_rbound", "geom_aabb"}
    for name in _array_fields(mx):
        assert _is_axis0(getattr(axes, name)) == (name in batched), name
        if name in batched:
            assert getattr(out, name).shape[0] == N
    assert axes.body_pos is None  # untouched fields are None leaves
    # Each switch alone writes only its fields.
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    rows = [f for f in randomize.MODEL_FIELDS]
    for row in rows:
        off = {r: False for r in rows}
        off[row] = True
        cfg = RandomizationConfig(**off, latency=False, external_force=False)
        m, ax = domain_randomize(mx, keys, cfg)
        zero = {name for name in _array_fields(mx) if _is_axis0(getattr(ax, name))}
        assert zero == set(randomize.MODEL_FIELDS[row]) | ({"actuator_forcerange"} if row == "battery" else set()), row
    m, ax = domain_randomize(mx, keys, RandomizationConfig(enabled=False))
    assert m is mx and all(leaf is None for leaf in jax.tree_util.tree_leaves(ax, is_leaf=lambda x: x is None))
    with pytest.raises(ValueError, match="terrain_steps"):
        domain_randomize(mjx.put_model(load_model("flat")), keys, RandomizationConfig(terrain_steps=True))
    with pytest.raises(ValueError, match="RandomizationConfig.mass_range"):
        RandomizationConfig(mass_range=(1.2, 0.8))


def test_terrain_steps_null_follows_the_scene():
    """terrain_steps null (the gait's default) is on exactly in a scene with box steps (its record's
    terrain_steps, vian_jax.sim.robot.scenes); true and false stay as given."""
    from vian_jax.sim.robot import scenes

    auto = RandomizationConfig(terrain_steps=None)
    assert auto.for_scene("steps").terrain_steps is True and auto.for_scene("flat").terrain_steps is False
    assert auto.for_scene(scenes.SCENES["steps"]).terrain_steps is True  # the record itself also does
    assert auto.terrain_steps is None  # a copy; auto unchanged
    for given in (True, False):
        cfg = RandomizationConfig(terrain_steps=given)
        assert cfg.for_scene("steps") is cfg and cfg.for_scene("flat") is cfg
    assert RandomizationConfig().terrain_steps is False  # the shared default (the backflip's): off
    with pytest.raises(ValueError, match="RandomizationConfig.terrain_steps: expected true, false or null, got 'yes'"):
        RandomizationConfig(terrain_steps="yes")


def test_episode_rows():
    cfg = RandomizationConfig()
    keys = jax.random.split(jax.random.PRNGKey(2), 200)
    ep = jax.vmap(lambda k: randomize.sample_episode_params(k, cfg, 0.004))(keys)
    lat = np.asarray(ep.latency_substeps)
    assert lat.min() == 0 and lat.max() == 10 and set(np.unique(lat)) == set(range(11))
    force = np.asarray(ep.force)
    assert force.shape == (200, 3) and np.abs(force).max() <= 3.0 and force.std() > 1.0
    assert randomize.max_latency_substeps(cfg, 0.004) == 10
    off = randomize.sample_episode_params(keys[0], RandomizationConfig(latency=False, external_force=False), 0.004)
    assert int(off.latency_substeps) == 0 and np.all(np.asarray(off.force) == 0)


def test_privileged_params(steps_model, sampled):
    mx, out, _ = sampled
    cfg = RandomizationConfig()
    ep = randomize.EpisodeParams(latency_substeps=jnp.array(5), force=jnp.array([3.0, 0.0, -3.0]))
    nominal = np.asarray(randomize.privileged_params(mx, mx, ep, cfg, 0.004))
    assert nominal.shape == (len(randomize.PRIVILEGED_NAMES),)
    named = dict(zip(randomize.PRIVILEGED_NAMES, nominal))
    assert named["mass"] == pytest.approx(0.0, abs=1e-6) and named["strength_FR_hip"] == pytest.approx(0.0, abs=1e-6)
    assert named["lateral_friction"] == pytest.approx((0.8 - 0.875) / 0.375, abs=1e-5)
    assert named["battery"] == pytest.approx(1.0, abs=1e-5) and named["motor_friction"] == pytest.approx(-1.0)
    assert named["latency"] == pytest.approx(0.0, abs=1e-5)  # 5 x 4 ms = 20 ms, the middle of [0, 40] ms
    assert named["force_x"] == pytest.approx(1.0) and named["force_z"] == pytest.approx(-1.0)
    one = jax.tree_util.tree_map(lambda x, a: x[7] if a == 0 else x, out, sampled[2])
    values = np.asarray(randomize.privileged_params(one, mx, ep, cfg, 0.004))
    assert np.all(np.abs(values) <= 1.0 + 1e-5)
    assert named["mass"] != values[0]


def test_latency_lags():
    # delay d substeps: substep k applies the target from ceil((d - k) / 5) control steps ago.
    assert latency_lags(jnp.array(0), 5).tolist() == [0, 0, 0, 0, 0]
    assert latency_lags(jnp.array(1), 5).tolist() == [1, 0, 0, 0, 0]
    assert latency_lags(jnp.array(3), 5).tolist() == [1, 1, 1, 0, 0]
    assert latency_lags(jnp.array(5), 5).tolist() == [1, 1, 1, 1, 1]
    assert latency_lags(jnp.array(7), 5).tolist() == [2, 2, 1, 1, 1]  # k = 2 at 5t + 2 - 7 = 5(t - 1)
    assert latency_lags(jnp.array(10), 5).tolist() == [2, 2, 2, 2, 2]


# --------------------------------------------------------------------------------------------
# Physics: one compiled control step (env.n_substeps MJX substeps), vmapped over models, states, targets,
# delays and forces; each batch entry changes one thing against the nominal entry.


@pytest.fixture(scope="module")
def physics():
    env = GaitEnv(GaitConfig(scene="flat"))  # the robot's rows on flat ground (the terrain steps: test_terrain_steps_rows)
    assert env.ctrl_buffer_len == 3
    n = env.n_substeps
    mx = env.sys
    fields = ("body_mass", "body_inertia", "body_ipos", "actuator_gainprm", "actuator_biasprm",
              "actuator_forcerange", "geom_friction", "dof_damping", "dof_frictionloss")
    off = {r: False for r in randomize.MODEL_FIELDS}
    key = jax.random.split(jax.random.PRNGKey(5), 1)

    def variant(row, lo_hi):
        cfg = RandomizationConfig(**{**off, row: True, f"{row}_range": lo_hi}, latency=False, external_force=False)
        m, _ = domain_randomize(mx, key, cfg)
        return {f: (getattr(m, f)[0] if getattr(m, f).ndim > getattr(mx, f).ndim else getattr(mx, f)) for f in fields}

    nominal = {f: getattr(mx, f) for f in fields}
    base_q = jnp.asarray(c.NOMINAL_JOINTS, jnp.float32)
    bent = base_q.at[1::3].add(0.3)  # thighs forward: a distinct target
    hold = jnp.tile(base_q[None], (3, 1))
    newer = jnp.stack([bent, base_q, base_q])
    entries = {  # name: (model fields, trunk vx, ctrl buffer, delay, force)
        "nominal": (nominal, 0.0, hold, 0, (0, 0, 0)),
        "heavy": (variant("mass", (1.2, 1.2)), 0.0, hold, 0, (0, 0, 0)),
        "light": (variant("mass", (0.8, 0.8)), 0.0, hold, 0, (0, 0, 0)),
        "weak": (variant("motor_strength", (0.8, 0.8)), 0.0, hold, 0, (0, 0, 0)),
        "strong": (variant("motor_strength", (1.2, 1.2)), 0.0, hold, 0, (0, 0, 0)),
        "low_battery": (variant("battery", (1.0, 1.0)), 0.0, hold, 0, (0, 0, 0)),
        "inertia": (variant("inertia", (1.5, 1.5)), 0.0, newer, 0, (0, 0, 0)),
        "inertia_ref": (nominal, 0.0, newer, 0, (0, 0, 0)),
        "damping": (variant("motor_friction", (0.05, 0.05)), 0.0, newer, 0, (0, 0, 0)),
        "frictionloss": (variant("joint_friction", (0.05, 0.05)), 0.0, newer, 0, (0, 0, 0)),
        "com": (variant("com_offset", (0.05, 0.05)), 0.0, hold, 0, (0, 0, 0)),
        "slippery": (variant("lateral_friction", (0.5, 0.5)), 1.0, hold, 0, (0, 0, 0)),
        "grippy": (variant("lateral_friction", (1.25, 1.25)), 1.0, hold, 0, (0, 0, 0)),
        "push_fwd": (nominal, 0.0, hold, 0, (3, 0, 0)),
        "push_back": (nominal, 0.0, hold, 0, (-3, 0, 0)),
        "delay_full": (nominal, 0.0, newer, n, (0, 0, 0)),  # one whole control step
        "delay_part": (nominal, 0.0, newer, n - 2, (0, 0, 0)),
        "old_only": (nominal, 0.0, hold, 0, (0, 0, 0)),
        "no_delay": (nominal, 0.0, newer, 0, (0, 0, 0)),
    }
    names = list(entries)
    stack = lambda xs: jnp.stack([jnp.asarray(x) for x in xs])  # noqa: E731
    model_fields = {f: stack([entries[n][0][f] for n in names]) for f in fields}
    sys_b = mx.tree_replace(model_fields)
    axes = jax.tree_util.tree_map(lambda _: None, mx).tree_replace({f: 0 for f in fields})

    mj = env.mj_model
    d = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, d, 0)
    mujoco.mj_forward(mj, d)
    data0 = mjx.put_data(mj, d)
    data_b = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (len(names), *jnp.shape(x))), data0)
    data_b = data_b.replace(qvel=data_b.qvel.at[:, 0].set(jnp.array([entries[n][1] for n in names])))
    buf = stack([entries[n][2] for n in names])
    delay = jnp.array([entries[n][3] for n in names], jnp.int32)
    force = jnp.array([entries[n][4] for n in names], jnp.float32)

    def one(sys, data, b, dl, f):
        old = env.sys
        env.sys = sys
        try:
            return env.physics_step(data, b, dl, f)
        finally:
            env.sys = old

    step = jax.jit(jax.vmap(one, in_axes=(axes, 0, 0, 0, 0)))
    first = step(sys_b, data_b, buf, delay, force)
    states = [first]
    for _ in range(24):
        states.append(step(sys_b, states[-1], buf, delay, force))
    return {n: i for i, n in enumerate(names)}, first, states


def test_mass_and_strength_reach_dynamics(physics):
    idx, _, states = physics
    z = np.asarray(states[-1].qpos[:, 2])  # trunk height after 0.5 s of standing
    assert z[idx["heavy"]] < z[idx["nominal"]] < z[idx["light"]]
    assert z[idx["weak"]] < z[idx["nominal"]] < z[idx["strong"]]
    # battery at 1 V of 16.8: torque limit 2 N m (standing needs about 5 at the knees), the robot sinks
    assert z[idx["low_battery"]] < z[idx["nominal"]] - 0.02
    force = np.asarray(states[-1].actuator_force)
    assert np.abs(force[idx["low_battery"]]).max() <= 33.5 * 1.0 / 16.8 + 1e-3


def test_other_model_rows_change_the_motion(physics):
    idx, _, states = physics
    q = np.stack([np.asarray(s.qpos) for s in states])
    for name, ref in (("inertia", "inertia_ref"), ("damping", "inertia_ref"), ("frictionloss", "inertia_ref"),
                      ("com", "nominal")):
        assert np.abs(q[:, idx[name]] - q[:, idx[ref]]).max() > 1e-5, name


def test_friction_reaches_contacts(physics):
    idx, _, states = physics
    x = np.asarray(states[-1].qpos[:, 0])  # thrown forward at 1 m/s while holding the pose
    assert x[idx["slippery"]] > x[idx["grippy"]] + 0.005


def test_external_force_moves_trunk(physics):
    idx, _, states = physics
    x = np.asarray(states[-1].qpos[:, 0])
    assert x[idx["push_fwd"]] > x[idx["nominal"]] > x[idx["push_back"]]
    applied = np.asarray(states[-1].xfrc_applied)
    trunk = 1
    assert applied[idx["push_fwd"], trunk, 0] == 3.0 and np.all(applied[idx["nominal"]] == 0)


def test_latency_delays_targets(physics):
    idx, first, _ = physics
    qpos = np.asarray(first.qpos)
    # n_substeps of delay = exactly one control step: the previous target is held all step.
    np.testing.assert_array_equal(qpos[idx["delay_full"]], qpos[idx["old_only"]])
    assert np.abs(qpos[idx["delay_full"]] - qpos[idx["no_delay"]]).max() > 1e-4
    # n - 2 substeps: the new target arrives at substep n - 2, the motion lies between the two.
    d3 = qpos[idx["delay_part"], 8]
    assert qpos[idx["old_only"], 8] < d3 < qpos[idx["no_delay"], 8] or qpos[idx["old_only"], 8] > d3 > qpos[idx["no_delay"], 8]
    ctrl = np.asarray(first.ctrl)
    np.testing.assert_allclose(ctrl[idx["delay_part"]], ctrl[idx["no_delay"]])  # last substep applies the new one
    np.testing.assert_allclose(ctrl[idx["delay_full"]], ctrl[idx["old_only"]])


# --------------------------------------------------------------------------------------------
# Every registered task WITH randomization, as training runs it: `wrap_for_training` (one randomized model
# per env made in the traced reset, the task's randomization_fn; Brax's EpisodeWrapper with a 20-step
# limit and AutoResetWrapper), batch of 4, 50 steps of random actions; the programs are the session's
# shared ones (tests/shared_envs.py). (tests/test_envs.py has the same checks without randomization.)

BATCH = shared_envs.BATCH
STEPS = 50


def _finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


def _dr_rollout(reset, step, action_size: int, seed: int):
    state = reset(shared_envs.keys(seed, 7))  # env i's model from key i of PRNGKey(7)
    key = jax.random.PRNGKey(seed + 1)
    states = []
    for _ in range(STEPS):
        key, sub = jax.random.split(key)
        state = step(state, jax.random.uniform(sub, (BATCH, action_size), minval=-1, maxval=1))
        states.append(state)
    return states


@pytest.fixture(scope="module", params=tasks.NAMES)
def randomized(request):
    programs = shared_envs.randomized(request.param)
    env, reset, step = programs.env, programs.reset, programs.step
    assert shared_envs.EPISODE == 20
    s0 = reset(shared_envs.keys(3, 7))
    return request.param, env, reset, step, s0, _dr_rollout(reset, step, env.action_size, 3)


def test_randomized_env_finite_and_deterministic(randomized):
    _, env, reset, step, s0, states = randomized
    assert _finite(s0.obs)
    for key, shape in env.observation_size.items():
        assert s0.obs[key].shape == (BATCH, *shape)
    for s in states:
        assert _finite(s.obs) and _finite(s.reward) and _finite(s.metrics)
    assert np.stack([np.asarray(s.reward) for s in states]).std() > 0
    again = _dr_rollout(reset, step, env.action_size, 3)
    for a, b in zip(states[::7], again[::7]):
        np.testing.assert_array_equal(a.obs["privileged_state"], b.obs["privileged_state"])
        np.testing.assert_array_equal(a.reward, b.reward)


def test_randomization_reaches_envs(randomized):
    name, _, _, _, s0, _ = randomized
    priv = np.asarray(s0.obs["privileged_state"])
    # The start states are identical; the critic's copy of the parameters differs between envs.
    assert np.any(priv.std(axis=0) > 1e-3)
    if name == "gait":
        params = priv[:, -len(randomize.PRIVILEGED_NAMES):]
        assert np.all(np.abs(params) <= 1.0 + 1e-5)
        named = dict(zip(randomize.PRIVILEGED_NAMES, params.std(axis=0)))
        for key in ("mass", "inertia", "strength_FR_hip", "lateral_friction", "battery", "com_x", "force_x"):
            assert named[key] > 0, key


def test_autoreset_restarts_episode(randomized):
    """After a fall or the 20-step limit Brax restores the first state; the env restarts its own bookkeeping."""
    name, env, _, _, _, states = randomized
    if name != "gait":
        pytest.skip("phase bookkeeping is gait-specific")
    rate_lo, rate_hi = env.config.action.rate_range
    dphase = env.config.ctrl_dt / float(env.reference.period)
    done = np.stack([np.asarray(s.done) for s in states])
    restarts = 0
    for t, b in zip(*np.nonzero(done[:-1])):
        before, after = states[t], states[t + 1]
        assert int(after.info["episode_step"][b]) == 1
        phase = float(after.info["phase"][b])
        assert env.config.init_phase + dphase * (1 + rate_lo) - 1e-6 <= phase <= env.config.init_phase + dphase * (1 + rate_hi) + 1e-6
        # the joint-position history restarted from the start pose
        np.testing.assert_allclose(after.info["q_hist"][b, 1:], before.info["initial"]["q_hist"][b, 1:], atol=1e-6)
        # per-episode randomization drawn anew
        assert np.any(np.asarray(before.info["episode"].force[b]) != np.asarray(after.info["episode"].force[b]))
        restarts += 1
    assert restarts >= BATCH  # every env hits the 20-step limit at least twice in 50 steps


# --------------------------------------------------------------------------------------------
# Pushes on the trunk (row ``pushes``, off by default).

PUSH_ONLY = {**{r: False for r in randomize.MODEL_FIELDS}, "latency": False, "external_force": False, "pushes": True}


def _push_episode(offset: float, interval: float, seed: int = 3) -> randomize.EpisodeParams:
    # float32, not weak-typed: the types the env's step returns, so that a jitted step compiles once
    return randomize.EpisodeParams(latency_substeps=jnp.zeros((), jnp.int32), force=jnp.zeros(3),
                                   push_interval=jnp.asarray(interval, jnp.float32),
                                   push_offset=jnp.asarray(offset, jnp.float32), push_key=jax.random.PRNGKey(seed))


def test_push_schedule_gives_whole_impulses_at_the_drawn_times():
    cfg = RandomizationConfig(**PUSH_ONLY, push_impulse_range=(4.0, 8.0), push_duration=0.1)
    ep = _push_episode(offset=0.5, interval=2.0)
    f = np.asarray(jax.vmap(lambda s: randomize.push_force(ep, s, cfg, 0.02))(jnp.arange(300)))
    active = np.flatnonzero(np.linalg.norm(f, axis=-1) > 0)
    # first push at 0.5 s = step 25, then every 2 s = 100 steps, each 0.1 s = 5 steps long
    np.testing.assert_array_equal(active, [s + k * 100 for k in range(3) for s in range(25, 30)])
    impulses = [f[25 + 100 * k: 30 + 100 * k].sum(0) * 0.02 for k in range(3)]
    for k, j in enumerate(impulses):
        push = f[25 + 100 * k: 30 + 100 * k]
        np.testing.assert_allclose(push, np.broadcast_to(push[0], push.shape))  # constant over the push
        assert j[2] == 0 and 4.0 <= np.linalg.norm(j) <= 8.0, j  # horizontal, |J| in range
    assert np.linalg.norm(impulses[0] - impulses[1]) > 0.1  # each push its own size and direction
    off = randomize.push_force(ep, jnp.asarray(27), dataclasses.replace(cfg, pushes=False), 0.02)
    assert np.all(np.asarray(off) == 0)
    with pytest.raises(ValueError, match="push_duration"):
        RandomizationConfig(push_duration=3.0)


def test_push_row_samples_a_schedule_and_leaves_the_other_draws():
    keys = jax.random.split(jax.random.PRNGKey(4), 200)
    on = jax.vmap(lambda k: randomize.sample_episode_params(k, RandomizationConfig(pushes=True), 0.005))(keys)
    off = jax.vmap(lambda k: randomize.sample_episode_params(k, RandomizationConfig(), 0.005))(keys)
    interval, offset = np.asarray(on.push_interval), np.asarray(on.push_offset)
    assert np.all((interval >= 2.0) & (interval <= 5.0)) and np.all((offset >= 0) & (offset < interval))
    np.testing.assert_array_equal(np.asarray(on.force), np.asarray(off.force))
    np.testing.assert_array_equal(np.asarray(on.latency_substeps), np.asarray(off.latency_substeps))
    assert np.all(np.asarray(off.push_interval) == 0)


@pytest.mark.slow
def test_a_push_changes_the_robots_velocity_by_impulse_over_mass():
    """6 N s on the A1 (12.453 kg in a1.xml) in the air without gravity: the centre of mass speeds up by
    6 / 12.453 = 0.482 m/s along the push, during the push's five control steps only. The same walk
    without the push (its first push 100 s away) is the baseline: the legs' motion alone moves the
    centre of mass's velocity by about 1e-3 m/s (the integrator's drift)."""
    env = tasks.make("gait", randomization=dict(PUSH_ONLY, push_impulse_range=(6.0, 6.0)))
    env.sys = env.sys.replace(opt=env.sys.opt.replace(gravity=jnp.zeros(3)))
    mj = env.mj_model
    mass = float(mj.body_mass[1:].sum())
    assert mass == pytest.approx(12.453, abs=1e-3)
    step = jax.jit(env.step)
    start = jax.jit(env.reset)(jax.random.PRNGKey(0))

    def com_velocities(offset):
        data = start.pipeline_state
        state = start.replace(pipeline_state=data.replace(qpos=data.qpos.at[2].add(1.0)),  # far above the floor
                              info={**start.info, "episode": _push_episode(offset=offset, interval=2.0)})
        v, d = [], mujoco.MjData(mj)
        for _ in range(13):
            d.qpos[:], d.qvel[:] = np.asarray(state.pipeline_state.qpos), np.asarray(state.pipeline_state.qvel)
            mujoco.mj_forward(mj, d)
            mujoco.mj_subtreeVel(mj, d)
            v.append(d.subtree_linvel[1].copy())
            state = step(state, jnp.zeros(env.action_size))
        return np.asarray(v), state.info["episode"]

    pushed, episode = com_velocities(0.1)  # steps 5-9
    calm, _ = com_velocities(100.0)
    assert np.abs(calm - calm[0]).max() < 3e-3
    dv = pushed - calm
    assert np.abs(dv[:6]).max() < 1e-5 and np.abs(dv[12] - dv[10]).max() < 1e-4  # before and after the push
    assert np.linalg.norm(dv[10]) == pytest.approx(6.0 / 12.453, rel=1e-3) and abs(dv[10, 2]) < 1e-4, dv[10]
    push = sum(np.asarray(randomize.push_force(episode, jnp.asarray(s), env.config.randomization, 0.02))
               for s in range(5, 10)) * 0.02
    np.testing.assert_allclose(dv[10], push / mass, atol=5e-4)


def test_scale_step_heights_by_hand():
    # two geoms: geom 0 the floor (left alone), geom 1 a 4 cm step standing on it, 0.2 m long, centred at x = 1
    fields = {"geom_pos": jnp.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.02]]]),
              "geom_size": jnp.array([[[5.0, 5.0, 0.1], [0.1, 1.0, 0.02]]]),
              "geom_rbound": jnp.array([[7.0, 1.005]]),
              "geom_aabb": jnp.array([[[0, 0, 0, 5.0, 5.0, 0.1], [0, 0, 0, 0.1, 1.0, 0.02]]])}
    out = randomize.scale_step_heights(fields, [1], 0.25)
    np.testing.assert_allclose(out["geom_pos"][0, 1], [1.0, 0.0, 0.005])  # still on the floor: z from 0 to 1 cm
    np.testing.assert_allclose(out["geom_size"][0, 1], [0.1, 1.0, 0.005])
    np.testing.assert_allclose(out["geom_rbound"][0, 1], np.sqrt(0.1**2 + 1.0**2 + 0.005**2), rtol=1e-6)
    np.testing.assert_allclose(out["geom_aabb"][0, 1], [0, 0, 0, 0.1, 1.0, 0.005])
    for name in fields:  # the floor is untouched
        np.testing.assert_array_equal(out[name][0, 0], fields[name][0, 0])


def test_the_terrain_curriculum_changes_the_step_heights_the_envs_carry(randomized):
    from vian_jax.learn.ppo import TerrainCurriculum

    name, env, _, step, s0, _ = randomized
    if not env.config.randomization.on("terrain_steps"):
        pytest.skip(f"task {name}: no terrain steps")
    programs = shared_envs.randomized(name)
    curriculum = TerrainCurriculum(tuple(int(i) for i in env.step_geom_ids), start=0.05, until=0.5)
    assert [curriculum.scale(p) for p in (0.0, 0.25, 0.5, 0.9)] == pytest.approx([0.05, 0.525, 1.0, 1.0])
    vmapped = programs.wrapped
    while not hasattr(vmapped, "randomized_fields"):
        vmapped = vmapped.env
    steps = np.asarray(env.step_geom_ids)
    before = vmapped.randomized_fields(s0)
    low = jax.jit(curriculum.apply, static_argnums=0)(programs.wrapped, s0, 0.05)
    after = vmapped.randomized_fields(low)
    np.testing.assert_allclose(after["geom_size"][:, steps, 2], 0.05 * before["geom_size"][:, steps, 2], rtol=1e-6)
    np.testing.assert_allclose(after["geom_pos"][:, steps, :2], before["geom_pos"][:, steps, :2])
    heights = 2 * np.asarray(before["geom_size"][:, steps, 2])
    assert heights.min() >= 0.02 - 1e-6 and heights.max() <= 0.06 + 1e-6  # Table I's sampled heights, one set per env
    # the envs step on the lowered steps, and carry them on (through Brax's automatic reset too)
    nxt = step(low, jnp.zeros((BATCH, env.action_size)))
    np.testing.assert_array_equal(vmapped.randomized_fields(nxt)["geom_size"], after["geom_size"])
    assert _finite(nxt.obs)
