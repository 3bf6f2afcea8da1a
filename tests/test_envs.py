"""Every registered task on CPU: jitted, vmapped reset/step on a batch of 4, without randomization.

MJX compiles slowly on CPU, so each task compiles two functions once per module and every test
reuses them. The same checks WITH randomization (through Brax's training wrappers and the task's
randomization_fn) live in tests/test_randomize.py, so that pytest-xdist runs the two halves on its
two workers at once.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from vian_jax import tasks
from vian_jax.motion.reference import sample
from vian_jax.tasks.gait import env as gait_lib
from vian_jax.sim.robot import kinematics

pytestmark = pytest.mark.slow

BATCH = 4
STEPS = 50


def _finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


@dataclasses.dataclass
class Compiled:
    name: str
    env: object
    reset: object
    step: object


@functools.cache
def _compile(name: str) -> Compiled:
    """`name`'s env (its default config, randomization off) with jitted, vmapped reset and step; once per process."""
    env = tasks.make(name, randomization={"enabled": False})
    return Compiled(name, env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step)))


@pytest.fixture(scope="module", params=tasks.NAMES)
def compiled(request) -> Compiled:
    return _compile(request.param)


def _keys(seed: int):
    return jax.random.split(jax.random.PRNGKey(seed), BATCH)


def _rollout(step, state, seed: int, action_size: int, steps: int = STEPS, zero: bool = False):
    key = jax.random.PRNGKey(seed)
    states = []
    for _ in range(steps):
        key, sub = jax.random.split(key)
        action = jnp.zeros((BATCH, action_size)) if zero else jax.random.uniform(sub, (BATCH, action_size), minval=-1, maxval=1)
        state = step(state, action)
        states.append(state)
    return states


@pytest.fixture(scope="module")
def plain_rollout(compiled):
    s0 = compiled.reset(_keys(0))
    return s0, _rollout(compiled.step, s0, seed=1, action_size=compiled.env.action_size)


@pytest.fixture(scope="module")
def zero_rollout(compiled):
    s0 = compiled.reset(_keys(0))
    return s0, _rollout(compiled.step, s0, seed=0, action_size=compiled.env.action_size, zero=True)


def test_shapes(compiled, plain_rollout):
    env = compiled.env
    s0, states = plain_rollout
    sizes = env.observation_size
    assert set(s0.obs) == {"state", "privileged_state"}
    for key, shape in sizes.items():
        assert s0.obs[key].shape == (BATCH, *shape)
        assert states[-1].obs[key].shape == (BATCH, *shape)
    assert s0.reward.shape == (BATCH,) and s0.done.shape == (BATCH,)
    assert isinstance(env.action_size, int) and env.action_size > 0
    assert set(s0.metrics) == set(states[-1].metrics)
    for key in env.config.reward.scales:
        assert f"reward/{key}" in s0.metrics
    for key in ("x_position", "nonfinite", "stamp_consistency", "movement_consistency"):
        assert key in s0.metrics
    if compiled.name == "gait":
        assert env.action_size == 21 and sizes == {"state": (79,), "privileged_state": (130,)}
        for key in ("forward_distance", "forward_velocity", "fall", "out_of_corridor"):
            assert key in s0.metrics


def test_random_actions_finite(plain_rollout):
    s0, states = plain_rollout
    assert _finite(s0.obs)
    for s in states:
        assert _finite(s.obs) and _finite(s.reward) and _finite(s.metrics)
    # The robot moved and the rewards are not constant.
    rewards = np.stack([np.asarray(s.reward) for s in states])
    assert rewards.std() > 0


def test_reward_is_sum_of_logged_terms(compiled, plain_rollout):
    _, states = plain_rollout
    s = states[10]
    total = sum(s.metrics[f"reward/{k}"] for k in compiled.env.config.reward.scales)
    np.testing.assert_allclose(s.reward, total, rtol=1e-5, atol=1e-5)


def test_deterministic(compiled, plain_rollout):
    _, states = plain_rollout
    again = _rollout(compiled.step, compiled.reset(_keys(0)), seed=1, action_size=compiled.env.action_size)
    for a, b in zip(states[::7], again[::7]):
        np.testing.assert_array_equal(a.obs["privileged_state"], b.obs["privileged_state"])
        np.testing.assert_array_equal(a.reward, b.reward)


def test_zero_action_follows_reference(compiled, zero_rollout):
    if compiled.name != "gait":
        pytest.skip("gait-specific action parameterization")
    env = compiled.env
    _, states = zero_rollout
    nominal = kinematics.feet_fk(jnp.asarray(gait_lib.c.NOMINAL_JOINTS, jnp.float32))
    dphase = env.config.ctrl_dt / float(env.reference.period)
    for t in (0, 1, 7, 30, 49):
        s = states[t]
        phase = np.mod(env.config.init_phase + (t + 1) * dphase, 1.0)
        np.testing.assert_allclose(s.info["phase"], np.full(BATCH, phase), atol=1e-5)
        ref = sample(env.reference, jnp.asarray(phase, jnp.float32))
        expected = np.asarray(nominal).copy()
        expected[:, 0] += np.asarray(ref["foot"][:, 0])
        expected[:, 2] += np.asarray(ref["foot"][:, 1])
        np.testing.assert_allclose(s.info["targets"], np.broadcast_to(expected, (BATCH, 4, 3)), atol=1e-5)
        # No latency without randomization: the applied joint targets are the IK of the foot targets.
        reached = kinematics.feet_fk(s.pipeline_state.ctrl)
        np.testing.assert_allclose(reached, s.info["targets"], atol=1e-4)
    # The open-loop trot moves the trunk forward.
    assert np.all(np.asarray(states[-1].metrics["forward_distance"]) > 0.05)


def test_contact_matches_c_engine(compiled, zero_rollout):
    """p_i against the MuJoCo C engine's contact forces at the same states (see docs/env.md)."""
    if compiled.name != "gait":
        pytest.skip("reads the gait's privileged layout")
    env = compiled.env
    _, states = zero_rollout
    m = env.mj_model
    d = mujoco.MjData(m)
    i0 = env.state_size + 22
    agree, total, stance = 0, 0, 0
    for s in states[::2]:
        for b in range(BATCH):
            d.qpos[:] = np.asarray(s.pipeline_state.qpos[b])
            d.qvel[:] = np.asarray(s.pipeline_state.qvel[b])
            d.ctrl[:] = np.asarray(s.pipeline_state.ctrl[b])
            mujoco.mj_forward(m, d)
            force = np.zeros(4)
            for i in range(d.ncon):
                con = d.contact[i]
                for k, g in enumerate(env.foot_geom_ids):
                    if g in (con.geom1, con.geom2):
                        f6 = np.zeros(6)
                        mujoco.mj_contactForce(m, d, i, f6)
                        force[k] += f6[0]
            truth = force > 1.0
            p = np.asarray(s.obs["privileged_state"][b, i0:i0 + 4]) > 0.5
            agree += int(np.sum(p == truth))
            total += 4
            stance += int(truth.sum())
    assert 0.2 * total < stance < 0.9 * total  # the trot has both stance and swing
    assert agree / total >= 0.98


def test_nan_guard(compiled, plain_rollout):
    s0, states = plain_rollout
    s = states[5]
    data = s.pipeline_state
    bad = data.replace(qvel=data.qvel.at[0].set(jnp.nan))
    out = compiled.step(s.replace(pipeline_state=bad), jnp.zeros((BATCH, compiled.env.action_size)))
    assert _finite(out.obs) and _finite(out.reward) and _finite(out.metrics)
    assert _finite(out.pipeline_state.qpos) and _finite(out.pipeline_state.qvel)
    assert float(out.done[0]) == 1.0 and float(out.metrics["nonfinite"][0]) == 1.0
    assert np.all(np.asarray(out.obs["state"][0]) == 0)
    assert float(out.reward[0]) == 0.0
    assert np.all(np.asarray(out.metrics["nonfinite"][1:]) == 0)
    # The next step starts a new episode from the initial pose.
    nxt = compiled.step(out, jnp.zeros((BATCH, compiled.env.action_size)))
    assert _finite(nxt.obs) and float(nxt.metrics["nonfinite"][0]) == 0.0
    if compiled.name == "gait":
        assert int(nxt.info["episode_step"][0]) == 1


def test_config_errors():
    with pytest.raises(KeyError, match="unknown field 'not_a_field'"):
        tasks.make("gait", not_a_field=1)
    with pytest.raises(KeyError, match="randomization: unknown field 'mas'"):
        tasks.make("gait", randomization={"mas": False})
    with pytest.raises(ValueError, match="no method _reward_<key> for \\['speed'\\]"):
        tasks.make("gait", reward={"scales": {"speed": 1.0}})
    with pytest.raises(ValueError, match="scale_range"):
        tasks.make("gait", action={"scale_range": (1.2, 1.5)})
    with pytest.raises(TypeError, match="history"):
        tasks.make("gait", history=2.5)
    with pytest.raises(ValueError, match="terrain_steps: needs scene='steps'.*got scene='flat'"):
        tasks.make("gait", scene="flat", randomization={"terrain_steps": True})  # true on flat ground: refused
    with pytest.raises(KeyError, match="unknown task"):
        tasks.make("walk")


def test_gaits_default_to_table_i_terrain_steps_and_flat_is_one_override():
    """The gait's default is the paper's Table I with its terrain steps: the steps scene, its steps randomized
    (terrain_steps null: on exactly when the scene has steps). scene='flat' alone is flat ground with the row
    off; terrain_steps=false keeps the steps fixed. The backflip stays on flat ground without the row."""
    from vian_jax.sim.robot import constants as c

    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    steps = tasks.make("gait")
    assert steps.config.randomization.terrain_steps is True and steps.step_geom_ids.size == c.NUM_STEPS
    models, axes = steps.randomization_fn(steps.sys, keys)
    assert axes.geom_size == 0 and np.ptp(np.asarray(models.geom_size[:, steps.step_geom_ids, 2])) > 0
    flat = tasks.make("gait", scene="flat")
    assert flat.config.randomization.terrain_steps is False and flat.step_geom_ids.size == 0
    models, axes = flat.randomization_fn(flat.sys, keys)
    assert axes.geom_size is None and axes.body_mass == 0  # the other rows as before
    fixed = tasks.make("gait", randomization={"terrain_steps": False})
    assert fixed.step_geom_ids.size == c.NUM_STEPS and fixed.randomization_fn(fixed.sys, keys)[1].geom_size is None
    flip = tasks.make("backflip")
    assert flip.config.scene == "flat" and flip.config.randomization.terrain_steps is False
    cfg = tasks.default_config("gait")
    assert cfg.scene == "steps" and cfg.randomization.terrain_steps is None


def test_config_is_an_omegaconf_structured_config():
    from omegaconf import OmegaConf

    for name in tasks.NAMES:
        cfg_cls = tasks.get(name).config_class
        conf = OmegaConf.structured(cfg_cls)
        conf = OmegaConf.merge(conf, OmegaConf.from_dotlist(["randomization.mass=false", "history=4"]))
        obj = OmegaConf.to_object(conf)
        assert isinstance(obj, cfg_cls) and obj.history == 4 and obj.randomization.mass is False
        _check_field_docstrings(cfg_cls)


def _check_field_docstrings(cls) -> None:
    """Every field's docstring, where the field is declared last: in the class or the nearest base
    (a task config's shared fields are `A1EnvConfig`'s)."""
    import inspect

    sources = [inspect.getsource(k).splitlines() for k in cls.__mro__ if dataclasses.is_dataclass(k)]
    for f in dataclasses.fields(cls):
        lines = next(src for src in sources if any(line.startswith(f"    {f.name}:") for line in src))
        idx = next(i for i, line in enumerate(lines) if line.startswith(f"    {f.name}:"))
        # the first line after the (possibly multi-line) field definition that is not part of it
        j = idx + 1
        while lines[j].startswith("        ") or lines[j].strip() == ")":
            j += 1
        doc = lines[j].strip()
        assert doc.startswith('"""') and len(doc) > 8, f"{cls.__name__}.{f.name} has no docstring"
        if dataclasses.is_dataclass(f.type) or (isinstance(f.type, str) and f.type.endswith("Config")):
            _check_field_docstrings(type(getattr(cls(), f.name)))


def test_corridor_heading_hand_values():
    # psi_cmd = clip(-gain * y, -max, max): gain 0.5 rad/m, max 0.3 rad
    got = gait_lib.corridor_heading(jnp.array([0.0, 0.2, -0.4, 1.0, -2.0]), 0.5, 0.3)
    np.testing.assert_allclose(np.asarray(got), [0.0, -0.1, 0.2, -0.3, 0.3], atol=1e-7)
    # yaw - command, wrapped to [-pi, pi)
    err = gait_lib.heading_error(jnp.array([0.1, 3.0, -3.0, 0.0]), jnp.array([-0.1, -0.3, 0.3, 0.0]))
    np.testing.assert_allclose(np.asarray(err), [0.2, 3.3 - 2 * np.pi, -3.3 + 2 * np.pi, 0.0], atol=1e-6)
    with pytest.raises(ValueError, match="steering"):
        tasks.make("gait", steering={"gain": -1.0})


def test_steering_turns_the_observed_heading_and_the_yaw_reward():
    """A trunk 0.4 m left of the line, facing +x: it observes the heading error to psi_cmd = -0.2 rad
    and r_body's yaw term is taken on that error; with gain 0 both see yaw 0. (On the gait programs of
    `compiled`: the default steering, every env of the batch moved; env 0 checked.)"""
    ref_env = tasks.make("gait", randomization={"enabled": False}, steering={"gain": 0.0})
    gait = _compile("gait")
    env = gait.env
    assert (env.config.steering.gain, env.config.steering.max_heading) == (0.5, 0.3)
    state = gait.reset(_keys(0))
    data = state.pipeline_state
    state = state.replace(pipeline_state=data.replace(qpos=data.qpos.at[:, 1].set(0.4)))
    first = jax.tree_util.tree_map(lambda x: x[0], state)
    trunk = env.trunk_state(first.pipeline_state)
    np.testing.assert_allclose(float(env.heading(trunk, first.info["start"])), 0.2, atol=1e-3)  # yaw 0 - (-0.2)
    np.testing.assert_allclose(float(ref_env.heading(trunk, first.info["start"])), 0.0, atol=1e-3)
    # the observed (sin, cos) of the heading: index after the joint history and gravity
    nxt = jax.tree_util.tree_map(lambda x: x[0], gait.step(state, jnp.zeros((BATCH, env.action_size))))
    i = 12 * env.config.history + 3
    sin_cos = np.asarray(nxt.obs["state"][i : i + 2])
    yaw = float(env.trunk_state(nxt.pipeline_state)["rpy"][2])
    np.testing.assert_allclose(sin_cos, [np.sin(yaw + 0.2), np.cos(yaw + 0.2)], atol=2e-3)
    quantities = {"trunk": env.trunk_state(nxt.pipeline_state), "heading": jnp.asarray(yaw + 0.2)}
    t = quantities["trunk"]
    want = np.exp(-3 * float(t["lin_vel"][1]) ** 2) + np.exp(-3 * (float(t["rpy"][0]) ** 2 + (yaw + 0.2) ** 2))
    np.testing.assert_allclose(float(env._reward_body_posture(quantities)), want, rtol=1e-5)


def test_steps_scene_keeps_every_touching_contact_in_its_eight_slots():
    """scene_steps.xml sets MJX's max_contact_points to 8 (4 feet x (floor + one step)) instead of one slot
    per foot x terrain pair (44). At robot poses all over the randomized steps (1 m either side of the
    corridor's middle, any yaw, feet on, into and above the terrain), every pair closer than 5 mm in
    the 44-slot collision pass is among the 8 slots, with the same distance."""
    from mujoco import mjx
    from mujoco.mjx._src import collision_driver

    from vian_jax.sim.randomize import domain_randomize, RandomizationConfig
    from vian_jax.sim.robot import constants as c
    from vian_jax.sim.robot.model import load_model, step_geom_ids, STEPS_MAX_CONTACTS

    limited = load_model("steps")
    assert STEPS_MAX_CONTACTS == 8 and int(limited.numeric("max_contact_points").data[0]) == 8
    spec = mujoco.MjSpec.from_file(str(c.SCENE_STEPS_XML))
    spec.delete(spec.numerics[0])
    every = spec.compile()
    # a foot sphere reaches two steps only across a floor gap under 2 radii; Table I's gaps are >= 0.18 m
    assert RandomizationConfig().step_width_range[0] > 2 * c.FOOT_RADIUS
    n = 256
    k = jax.random.split(jax.random.PRNGKey(0), 6)
    row = RandomizationConfig(**{r: False for r in ("mass", "inertia", "motor_strength", "motor_friction", "lateral_friction",
                                                    "battery", "joint_friction", "com_offset")}, terrain_steps=True)
    yaw = jax.random.uniform(k[0], (n,), minval=-np.pi, maxval=np.pi)
    tilt = jax.random.uniform(k[1], (n, 2), minval=-0.3, maxval=0.3)
    quat = jax.vmap(lambda y, t: jnp.array([jnp.cos(y / 2), t[0] / 2, t[1] / 2, jnp.sin(y / 2)]))(yaw, tilt)
    quat = quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)
    xy = jax.random.uniform(k[2], (n, 2), minval=jnp.array([0.2, -1.0]), maxval=jnp.array([5.0, 1.0]))
    z = jax.random.uniform(k[3], (n, 1), minval=0.2, maxval=0.32)
    joints = jnp.asarray(c.NOMINAL_JOINTS) + jax.random.uniform(k[4], (n, 12), minval=-0.4, maxval=0.4)
    qpos = jnp.concatenate([xy, z, quat, joints], axis=-1)

    def contacts(mj):
        mx = mjx.put_model(mj)
        models, axes = domain_randomize(mx, jax.random.split(k[5], n), row)

        def one(m, q):
            d = mjx.kinematics(m, mjx.make_data(m).replace(qpos=q))
            con = collision_driver.collision(m, d)._impl.contact
            return con.geom, con.dist

        geom, dist = jax.jit(jax.vmap(one, in_axes=(axes, 0)))(models, qpos)
        return np.asarray(geom), np.asarray(dist)

    (g_all, d_all), (g_lim, d_lim) = contacts(every), contacts(limited)
    assert g_all.shape[1] == 44 and g_lim.shape[1] == 8
    steps = set(step_geom_ids(every).tolist())
    assert len(steps) == c.NUM_STEPS
    on_steps = both = 0
    for i in range(n):
        near = {(int(a), int(b)): round(float(dd), 6) for (a, b), dd in zip(g_all[i], d_all[i]) if dd < 0.005}
        kept = {(int(a), int(b)): round(float(dd), 6) for (a, b), dd in zip(g_lim[i], d_lim[i]) if dd < 0.005}
        assert near == kept, (i, near, kept)
        on_steps += any(b in steps or a in steps for a, b in near)
        both += any(a in steps or b in steps for a, b in near) and any(a == 0 or b == 0 for a, b in near)
    assert on_steps > n // 4 and both > 0, (on_steps, both)  # poses on steps, and on a step and the floor at once
