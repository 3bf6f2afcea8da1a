"""rollout: chunked trials that stop once every outcome is known give the full rollout's measures."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.tree_util import Partial

from vian_jax import tasks
from vian_jax.learn import timing
from vian_jax.sim import rollout as rollout_lib
from vian_jax.sim.rollout import rollout
from vian_jax.tasks.gait.record import gait_trace, outcomes_known, trial_metrics
from vian_jax.motion.reference import sine_reference

ACTIONS = 21  # the gait env's: foot scales and offsets, phase rate


def _policy(scale, obs, key):
    obs = obs["state"] if isinstance(obs, dict) else obs
    return scale * jnp.tanh(obs[..., :12].sum(-1, keepdims=True)) * jnp.ones(obs.shape[:-1] + (ACTIONS,)), {}


@pytest.mark.slow
def test_stopping_at_known_outcomes_keeps_every_measure():
    env = tasks.make("gait", reference=sine_reference())
    assert env.action_size == ACTIONS
    policy = Partial(_policy, jnp.float32(0.2))  # the scale is data of the compiled program
    rng, steps, distance, corridor = jax.random.PRNGKey(3), 120, 0.05, 0.02
    full = rollout(env, policy, rng, 6, steps, env.randomization_fn, trace=gait_trace, chunk=20)
    cut = rollout(env, policy, rng, 6, steps, env.randomization_fn, trace=gait_trace, chunk=20,
                  until=lambda t: outcomes_known(t, distance, corridor))
    assert full["alive"].shape[0] == steps
    assert cut["alive"].shape[0] < steps and cut["alive"].shape[0] % 20 == 0
    for key in cut:  # the same steps, the same values
        np.testing.assert_array_equal(cut[key], full[key][: len(cut[key])])
    dt = float(env.dt)
    assert trial_metrics(cut, dt, distance, corridor) == trial_metrics(full, dt, distance, corridor)

    # Compiled ahead with other parameters (as training does with the initial network), the same rollout
    # runs in those programs: nothing is traced or compiled, and the arrays are the same.
    def evaluation(env, policy):
        rollout(env, policy, rng, 6, steps, env.randomization_fn, trace=gait_trace, chunk=20,
                until=lambda t: outcomes_known(t, distance, corridor))
        raise AssertionError("precompile ran the rollout")

    assert not rollout_lib.has_programs(env)
    assert rollout_lib.precompile(evaluation, env, Partial(_policy, jnp.float32(0.7)))
    assert rollout_lib.has_programs(env)
    spans = timing.CompileSpans()
    jax.monitoring.register_event_time_span_listener(spans)
    try:
        again = rollout(env, policy, rng, 6, steps, env.randomization_fn, trace=gait_trace, chunk=20)
        assert spans.spans == [], "the precompiled rollout traced or compiled again"
        other = rollout(env, policy, rng, 5, steps, env.randomization_fn, trace=gait_trace, chunk=20)  # another trial count
        assert spans.spans and other["alive"].shape == (steps, 5)
    finally:
        jax.monitoring.unregister_event_time_span_listener(spans)
    for key in full:
        np.testing.assert_array_equal(again[key], full[key])
    assert not rollout_lib.precompile(lambda env: None, env)  # no rollout in it: it ran in full


@pytest.mark.slow
def test_chunks_give_the_single_scan_result_and_a_plain_function_policy_works():
    env = tasks.make("gait", reference=sine_reference(), randomization={"enabled": False})
    rng = jax.random.PRNGKey(0)
    one = rollout(env, lambda o, k: _policy(0.1, o, k), rng, 2, 30, None, trace=gait_trace, chunk=30)
    many = rollout(env, lambda o, k: _policy(0.1, o, k), rng, 2, 30, None, trace=gait_trace, chunk=7)
    assert many["xy"].shape[0] == 30
    for key in one:
        np.testing.assert_allclose(many[key], one[key], rtol=0, atol=1e-6)


def test_outcomes_known_needs_an_event_in_every_trial():
    traj = {"alive": np.ones((3, 2)), "done": np.zeros((3, 2)), "xy": np.zeros((3, 2, 2))}
    assert not outcomes_known(traj, 1.0, 0.5)
    traj["xy"][2, 0, 0] = 1.2  # trial 0 reaches the distance
    assert not outcomes_known(traj, 1.0, 0.5)
    traj["done"][1, 1] = 1.0  # trial 1 ends
    assert outcomes_known(traj, 1.0, 0.5)
    traj["alive"][1:, 1] = 0.0  # ...but only after it had already ended: no event while alive
    traj["done"][0, 1] = 0.0
    assert not outcomes_known(traj, 1.0, 0.5)
