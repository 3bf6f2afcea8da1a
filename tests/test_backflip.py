"""Backflip task (vian_jax/tasks/backflip/env.py) and its evaluation (vian_jax/tasks/backflip/record.py), on CPU.

Two MJX envs, shared through module-scoped fixtures: one without randomization on a hand-made reference
with round timings (compiled here), one with the paper's randomization on the built-in clip (the session's
shared programs, tests/shared_envs.py, which tests/test_randomize.py steps too).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import shared_envs

from vian_jax import tasks
from vian_jax.motion.reference import Reference
from vian_jax.tasks.backflip import env as bf

STEPS = 50
BATCH = 4
#: Episode limit of the plain env's rollout: Brax's auto-reset at step 20 must restart the key-frame clock.
EPISODE = 20


def hand_reference() -> Reference:
    """61 samples over 1.2 s (dt 0.02 s), key frames every 10 samples (0.2 s), a flight from 25 to 44."""
    n = 61
    t = np.linspace(0.0, 1.2, n)
    contact = np.ones((n, 4), np.float32)
    contact[15:, :2] = 0.0  # front feet up from sample 15
    contact[25:45, :] = 0.0  # flight
    contact[45:, :] = 1.0
    beta = np.clip((t - 0.4) / 0.6, 0.0, 1.0) * 2 * np.pi
    foot = np.zeros((n, 4, 2), np.float32)
    foot[..., 1] = 0.03 * np.sin(2 * np.pi * t)[:, None]
    vel = np.gradient(foot, t, axis=0).astype(np.float32)
    return Reference(foot=jnp.asarray(foot), contact=jnp.asarray(contact), foot_vel=jnp.asarray(vel),
                     beta=jnp.asarray(beta, jnp.float32), period=jnp.asarray(1.2, jnp.float32),
                     keyframes=jnp.asarray(np.arange(0, 61, 10), jnp.int32), periodic=False)


def _compiled_rollout(env, episode_length: int):
    """jit(key, actions) -> (first state, per-step (obs, reward, done, metrics, targets, seg, s)) through
    Brax's training wrappers (episode limit and auto-reset, as in training)."""
    from brax.envs.wrappers.training import wrap

    rfn = env.randomization_fn

    def run(key, actions):
        k_model, k_reset = jax.random.split(key)
        randomization = None if rfn is None else (lambda m: rfn(m, jax.random.split(k_model, BATCH)))
        venv = wrap(env, episode_length=episode_length, action_repeat=1, randomization_fn=randomization)
        state = venv.reset(jax.random.split(k_reset, BATCH))

        def step(st, a):
            st = venv.step(st, a)
            return st, (st.obs, st.reward, st.done, st.metrics, st.info["targets"], st.info["seg"], st.info["s"])

        return state, jax.lax.scan(step, state, actions)[1]

    return jax.jit(run)


def _actions(seed: int) -> jax.Array:
    """(STEPS, BATCH, 13): env 0 zeros, env 1 zero joints with interval factor 2 (a = +1), envs 2-3 random."""
    a = np.zeros((STEPS, BATCH, bf.ACTION_SIZE), np.float32)
    a[:, 1, bf.ACTION_INTERVAL] = 1.0
    a[:, 2:] = np.random.default_rng(seed).uniform(-1, 1, (STEPS, 2, bf.ACTION_SIZE))
    return jnp.asarray(a)


@pytest.fixture(scope="module")
def plain():
    env = tasks.make("backflip", reference=hand_reference(), randomization={"enabled": False},
                    plan={"time_scale": 1.0})
    run = _compiled_rollout(env, episode_length=EPISODE)
    return env, run, run(jax.random.PRNGKey(0), _actions(0))


def _randomized_rollout(seed: int, actions: jax.Array):
    """(first state, per-step (obs, reward, done, metrics, targets, seg, s), stacked) of the randomized backflip
    (the paper's randomization, the built-in clip) through the session's shared programs (tests/shared_envs.py:
    training's wrappers, one randomized model per env from `seed`, episodes of 20 steps)."""
    programs = shared_envs.randomized("backflip")
    state = first = programs.reset(shared_envs.keys(seed, seed + 1))
    steps = []
    for a in actions:
        state = programs.step(state, a)
        steps.append((state.obs, state.reward, state.done, state.metrics, state.info["targets"], state.info["seg"],
                      state.info["s"]))
    return first, jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *steps)


@pytest.fixture(scope="module")
def randomized():
    assert shared_envs.BATCH == BATCH
    out1 = _randomized_rollout(3, _actions(1))
    out2 = _randomized_rollout(3, _actions(1))
    return shared_envs.randomized("backflip").env, out1, out2


# ---- pure functions ---------------------------------------------------------------------------


def test_keyframe_roles_from_contacts():
    ref = hand_reference()
    roles = bf.keyframe_roles(np.asarray(ref.contact), np.asarray(ref.keyframes))
    assert roles == ("stand", "crouch", "push", "tuck", "reach", "land", "finish")


def test_keyframe_roles_need_a_flight():
    contact = np.ones((30, 4))
    with pytest.raises(ValueError, match="all four feet up"):
        bf.keyframe_roles(contact, np.array([0, 10, 29]))


def test_builtin_clip_roles():
    ref = bf.default_reference()
    roles = bf.keyframe_roles(np.asarray(ref.contact), np.asarray(ref.keyframes))
    assert roles[0] == "stand" and roles[-1] == "finish"
    assert "crouch" in roles and "tuck" in roles and "land" in roles


def test_map_action_bounds():
    cfg = bf.BackflipActionConfig(joint_range=(0.1, 0.5, 0.4), interval_range=(0.5, 2.0))
    off, factor = bf.map_action(jnp.zeros(13), cfg)
    np.testing.assert_allclose(off, 0.0)
    assert float(factor) == 1.0
    a = jnp.concatenate([jnp.ones(12), jnp.array([-1.0])])
    off, factor = bf.map_action(a, cfg)
    np.testing.assert_allclose(off, np.tile([0.1, 0.5, 0.4], 4), rtol=1e-6)
    assert float(factor) == pytest.approx(0.5)
    assert float(bf.map_action(jnp.full(13, 5.0), cfg)[1]) == pytest.approx(2.0)


def test_clock_and_interpolation_by_hand():
    # interval 0.1 s at dt 0.02 s: five steps per segment
    seg, s = jnp.ones((), jnp.int32), jnp.zeros(())
    seen = []
    for _ in range(6):
        seg, s, reached = bf.advance_clock(seg, s, 0.02, jnp.asarray(0.1), 3)
        seen.append((int(seg), round(float(s), 5), bool(reached)))
    assert seen[:5] == [(1, 0.2, False), (1, 0.4, False), (1, 0.6, False), (1, 0.8, False), (2, 0.0, True)]
    assert seen[5] == (2, 0.2, False)
    q0, q1 = jnp.zeros(12), jnp.arange(12.0)
    np.testing.assert_allclose(bf.segment_targets(q0, q1, jnp.asarray(0.5)), np.arange(12.0) / 2)
    np.testing.assert_allclose(bf.segment_targets(q0, q1, jnp.asarray(1.7)), np.arange(12.0))
    # past the last key frame the clock stops
    seg, s, reached = bf.advance_clock(jnp.asarray(3), jnp.asarray(0.0), 0.02, jnp.asarray(0.1), 3)
    assert (int(seg), float(s), bool(reached)) == (3, 0.0, False)
    times = jnp.array([0.0, 1.0, 3.0])
    assert float(bf.video_time(jnp.asarray(2), jnp.asarray(0.25), times)) == pytest.approx(1.5)
    assert float(bf.video_time(jnp.asarray(3), jnp.asarray(0.0), times)) == pytest.approx(3.0)


def test_pitch_sign_and_unwrap():
    a = 0.3  # nose up by 0.3 rad: rotation about -y
    rot = jnp.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    assert float(bf.pitch_angle(rot)) == pytest.approx(0.3, abs=1e-6)
    cum = jnp.zeros(())
    for ang in np.linspace(0, 2 * np.pi, 40)[1:]:
        wrapped = jnp.asarray(math.atan2(math.sin(ang), math.cos(ang)))
        cum = bf.unwrap_step(cum, wrapped)
    assert float(cum) == pytest.approx(2 * np.pi, abs=1e-5)


def _detector_run(betas, feet, crash=None, dt=0.02):
    cfg = bf.BackflipSuccessConfig()
    p = bf.initial_progress()
    crash = np.zeros(len(betas), bool) if crash is None else crash
    succ, land = [], []
    for b, f, c in zip(betas, feet, crash):
        p, landing = bf.success_update(p, jnp.asarray(b), jnp.zeros(()), jnp.asarray(0.25), jnp.asarray(f),
                                       jnp.asarray(c), dt, cfg)
        succ.append(float(p.success))
        land.append(bool(landing))
    return np.array(succ), np.array(land)


def test_success_after_full_turn_and_one_second_upright():
    up = np.linspace(0, 2 * np.pi, 25)  # 0.5 s of flight through 2 pi
    betas = np.concatenate([np.zeros(10), up, np.full(60, 2 * np.pi)])
    feet = np.concatenate([np.ones(10), np.zeros(25), np.ones(60)])
    succ, land = _detector_run(betas, feet)
    landing = int(np.argmax(land))
    assert landing == 35
    first = int(np.argmax(succ > 0))
    assert first == landing + 49  # 50 upright steps of 0.02 s = 1 s, counted from the landing step
    assert succ[-1] == 1.0


def test_no_success_on_crash_short_turn_or_short_hold():
    up = np.linspace(0, 2 * np.pi, 25)
    betas = np.concatenate([np.zeros(10), up, np.full(60, 2 * np.pi)])
    feet = np.concatenate([np.ones(10), np.zeros(25), np.ones(60)])
    crash = np.zeros(95, bool)
    crash[36] = True
    assert _detector_run(betas, feet, crash)[0].max() == 0.0
    half = np.concatenate([np.zeros(10), np.linspace(0, 4.0, 25), np.full(60, 4.0)])
    assert _detector_run(half, feet)[0].max() == 0.0
    assert _detector_run(betas[:80], feet[:80])[0].max() == 0.0  # only 0.9 s after landing
    fell = betas.copy()
    fell[60:] = 2 * np.pi + 1.2  # tips over backwards 0.5 s after landing
    assert _detector_run(fell, feet)[0].max() == 0.0


def test_body_clearance_standing_and_upside_down():
    import mujoco

    from vian_jax.sim.robot import constants as c
    from vian_jax.sim.robot.model import load_model

    m = load_model("flat")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    ids = bf.BackflipEnv._body_ids(m)
    knee = c.NOMINAL_HEIGHT - c.L_THIGH * math.cos(0.9) - 0.015  # knees are the lowest non-foot points
    got = float(bf.body_clearance(jnp.asarray(d.xpos), jnp.asarray(d.xmat.reshape(-1, 3, 3)), ids))
    assert got == pytest.approx(knee, abs=2e-3)
    d.qpos[2] = 0.05
    d.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # upside down, trunk 5 cm above the floor
    mujoco.mj_forward(m, d)
    assert float(bf.body_clearance(jnp.asarray(d.xpos), jnp.asarray(d.xmat.reshape(-1, 3, 3)), ids)) < 0.0


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="interval_range"):
        bf.BackflipConfig(action=bf.BackflipActionConfig(interval_range=(1.2, 2.0)))
    with pytest.raises(ValueError, match="plan.source"):
        bf.BackflipConfig(plan=bf.BackflipPlanConfig(source="dance"))
    with pytest.raises(ValueError, match="no method _reward_<key>"):
        tasks.make("backflip", reference=hand_reference(), reward={"scales": {"angle": 2.0, "nope": 1.0}})
    with pytest.raises(ValueError, match="aperiodic"):
        from vian_jax.motion.reference import sine_reference

        tasks.make("backflip", reference=sine_reference())


# ---- the environment --------------------------------------------------------------------------


def test_plain_env_shapes_and_finite(plain):
    env, _, (state, (obs, reward, done, metrics, targets, seg, prog)) = plain
    assert env.action_size == 13
    assert state.obs["state"].shape == (BATCH, env.observation_size["state"][0])
    assert obs["privileged_state"].shape == (STEPS, BATCH, env.observation_size["privileged_state"][0])
    assert reward.shape == (STEPS, BATCH)
    for x in (obs["state"], obs["privileged_state"], reward, targets):
        assert np.all(np.isfinite(np.asarray(x)))
    for key in env.config.reward.scales:
        assert f"reward/{key}" in metrics
        assert np.all(np.isfinite(np.asarray(metrics[f"reward/{key}"])))
    total = sum(np.asarray(metrics[f"reward/{k}"]) for k in env.config.reward.scales)
    np.testing.assert_allclose(total, np.asarray(reward), rtol=1e-5, atol=1e-5)
    assert set(bf.BackflipEnv.metric_names()) <= set(metrics)
    # r_a = exp(-5 (beta_ref - beta)^2) with weight 2 (paper), from the logged angles
    beta_ref, beta = np.asarray(metrics["beta_ref"]), np.asarray(metrics["pitch_rotation"])
    np.testing.assert_allclose(np.asarray(metrics["reward/angle"]), 2.0 * np.exp(-5.0 * (beta_ref - beta) ** 2), rtol=1e-5, atol=1e-6)


def test_zero_action_targets_follow_the_key_frames(plain):
    env, _, (_, (_, _, done, metrics, targets, seg, prog)) = plain
    poses = np.asarray(env.plan.poses)
    t0 = np.asarray(targets[:, 0])
    # segments are 0.2 s = 10 control steps; step i (0-based) ends at s = (i + 1) / 10
    np.testing.assert_allclose(t0[4], 0.5 * (poses[0] + poses[1]), atol=1e-5)
    np.testing.assert_allclose(t0[9], poses[1], atol=1e-5)
    np.testing.assert_allclose(t0[14], 0.5 * (poses[1] + poses[2]), atol=1e-5)
    np.testing.assert_allclose(t0[19], poses[2], atol=1e-5)
    assert np.asarray(metrics["keyframe"])[9, 0] == 2.0
    # env 1: interval factor 2, so the first segment takes 20 steps
    t1 = np.asarray(targets[:, 1])
    np.testing.assert_allclose(t1[9], 0.5 * (poses[0] + poses[1]), atol=1e-5)
    np.testing.assert_allclose(t1[19], poses[1], atol=1e-5)
    assert np.asarray(metrics["interval_factor"])[0, 1] == pytest.approx(2.0)
    # the reference clock: video time 0.1 s after 5 steps at factor 1, after 10 steps at factor 2
    assert np.asarray(metrics["video_time"])[4, 0] == pytest.approx(0.1, abs=1e-5)
    assert np.asarray(metrics["video_time"])[9, 1] == pytest.approx(0.1, abs=1e-5)
    # the rewards' reference runs on elapsed time (reward.reference_clock='time'), whatever the intervals
    want = 0.02 * np.arange(1, EPISODE + 1)
    for j in (0, 1):
        np.testing.assert_allclose(np.asarray(metrics["reference_time"])[:EPISODE, j], want, atol=1e-5)


def test_elapsed_reference_clock_by_hand():
    times = jnp.array([0.5, 1.0, 3.0])
    # t_0 + elapsed / time_scale, held at the last key frame
    assert float(bf.elapsed_video_time(jnp.asarray(0.2), 0.5, times)) == pytest.approx(0.9)
    assert float(bf.elapsed_video_time(jnp.asarray(2.0), 0.5, times)) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="reference_clock"):
        tasks.make("backflip", reward={"reference_clock": "video"})


def test_randomized_env_finite_and_deterministic(randomized):
    env, (s1, traj1), (s2, traj2) = randomized
    obs, reward, done, metrics, targets, _, _ = traj1
    for x in (obs["state"], obs["privileged_state"], reward, targets):
        assert np.all(np.isfinite(np.asarray(x)))
    assert np.all(np.asarray(metrics["nonfinite"]) == 0)
    for a, b in zip(jax.tree.leaves(traj1), jax.tree.leaves(traj2)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # one randomized model per env: the critic's parameter block differs between envs
    from vian_jax.sim import randomize

    params = np.asarray(obs["privileged_state"])[0, :, -len(randomize.PRIVILEGED_NAMES):]
    assert np.all(np.abs(params) <= 1.0 + 1e-5)
    assert not np.allclose(params[0], params[1])


def test_auto_reset_restarts_the_clock(plain):
    _, _, (_, (_, _, done, metrics, targets, seg, prog)) = plain
    done = np.asarray(done)
    assert done[EPISODE - 1, :2].all() and not done[: EPISODE - 1, :2].any()  # truncation by the episode limit
    # the step after Brax's auto-reset starts the plan over: first segment, one step in
    np.testing.assert_array_equal(np.asarray(seg)[EPISODE, :2], [1, 1])
    np.testing.assert_allclose(np.asarray(prog)[EPISODE, :2], [0.1, 0.05], atol=1e-5)
    assert np.asarray(metrics["pitch_rotation"])[EPISODE, 0] == pytest.approx(0.0, abs=0.05)


# ---- evaluation -------------------------------------------------------------------------------


def test_trial_metrics_by_hand():
    from vian_jax.tasks.backflip import record as be

    steps, trials = 10, 2
    traj = {k: np.zeros((steps, trials), np.float32) for k in be.TRACE_KEYS}
    traj["alive"] = np.ones((steps, trials), np.float32)
    traj["done"] = np.zeros((steps, trials), np.float32)
    traj["max_rotation"][:, 0] = np.linspace(0, 6.3, steps)
    traj["landing"][4, 0] = 1.0
    traj["tilt"][:, 0] = 0.2
    traj["x_position"][4, 0] = -0.3
    traj["y_position"][4, 0] = 0.4
    traj["success"][7:, 0] = 1.0
    traj["angle_consistency"][:, 0] = 0.5
    traj["crash"][3, 1] = 1.0
    traj["alive"][4:, 1] = 0.0
    out = be.trial_metrics(traj, 0.1, hold_time=0.2)
    assert out[0]["success"] and out[0]["success_time"] == pytest.approx(0.8)
    assert out[0]["landing_distance"] == pytest.approx(0.5)
    assert out[0]["landing_tilt"] == pytest.approx(0.2)
    assert out[0]["max_rotation"] == pytest.approx(6.3)
    assert out[0]["angle_consistency"] == pytest.approx(0.5)
    assert not out[1]["success"] and out[1]["crashed"] and out[1]["steps"] == 4 and math.isnan(out[1]["landing_tilt"])
    summary = be.summarize_backflip(out)
    assert summary["success_rate"] == 0.5 and summary["crash_rate"] == 0.5
    table = be.format_backflip_table({**summary, "variant": "vian"})
    assert "0.50" in table


def test_open_loop_plan_flips_in_the_c_engine():
    from vian_jax.tasks.backflip import record as be

    r = be.open_loop_check()
    assert r["roles"] == ("stand", "crouch", "push", "tuck", "reach", "land", "finish")
    # action 0 is a flip: a real jump, a full backward turn and a landing on the feet close to upright
    assert r["peak_height"] > 0.45
    assert r["max_rotation"] > 2 * np.pi - 0.5
    assert r["landing_time"] is not None and r["landing_tilt"] < 0.5
    assert r["crash_time"] is None
    assert r["success"]  # and it stands for 1 s after the landing
