"""RandomizedVmap: one randomized model per env, made inside the traced reset (no seed in the program)."""

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import shared_envs

from vian_jax.sim.envs.wrappers import INFO_KEY, RandomizedVmap, reset_keys

N = shared_envs.BATCH


@pytest.fixture(scope="module")
def shared():
    """The randomized gait env (the built-in clip), wrapped as training wraps it (`wrap_for_training`:
    `RandomizedVmap` inside Brax's episode limit and automatic reset), and its jitted reset and step: the
    session's shared programs (tests/shared_envs.py)."""
    return shared_envs.randomized("gait")


@pytest.fixture(scope="module")
def env(shared):
    return shared.env


def _keys(seed: int):
    k_reset, k_model = jax.random.split(jax.random.PRNGKey(seed))
    return jax.random.split(k_reset, N), jax.random.split(k_model, N)


@pytest.mark.slow
def test_each_env_gets_the_model_brax_would_give_it_and_keeps_it(shared):
    env = shared.env
    reset_k, model_k = _keys(0)
    state = shared.reset(reset_keys(reset_k, model_k))
    models, axes = env.randomization_fn(env.sys, model_k)  # what Brax's eager wrapper would hold
    for name in ("body_mass", "geom_friction", "actuator_gainprm"):
        assert getattr(axes, name) == 0, name
    stored = [np.asarray(v) for v in state.info[INFO_KEY]]
    expected = [np.asarray(x) for x, a in zip(jax.tree.leaves(models, is_leaf=lambda x: x is None),
                                                jax.tree.leaves(axes, is_leaf=lambda x: x is None)) if a is not None]
    assert len(stored) == len(expected) > 3  # the randomized leaves, in model order
    for got, want in zip(stored, expected):
        np.testing.assert_array_equal(got, want)
    # envs differ from each other (the friction is one value per env)
    friction = np.asarray(models.geom_friction[:, 0, 0])
    assert len(np.unique(friction)) == N
    nxt = shared.step(state, jnp.zeros((N, env.action_size)))
    for before, after in zip(state.info[INFO_KEY], nxt.info[INFO_KEY]):
        np.testing.assert_array_equal(np.asarray(before), np.asarray(after))
    assert np.all(np.isfinite(np.asarray(nxt.obs["state"] if isinstance(nxt.obs, dict) else nxt.obs)))


@pytest.mark.slow
def test_the_stepped_model_is_the_env_own_one(shared):
    """Two envs with the same reset key but different models move differently; with the same
    model key they move identically (the model, not the key, is what differs)."""
    reset_k, model_k = _keys(1)
    same_reset = jnp.repeat(reset_k[:1], N, axis=0)
    action = jnp.full((N, shared.env.action_size), 0.3, jnp.float32)  # not weak-typed: the shared step as compiled
    differ = shared.step(shared.reset(reset_keys(same_reset, model_k)), action)
    alike = shared.step(shared.reset(reset_keys(same_reset, jnp.repeat(model_k[:1], N, axis=0))), action)
    q_differ, q_alike = np.asarray(differ.pipeline_state.qpos), np.asarray(alike.pipeline_state.qpos)
    assert np.ptp(q_alike, axis=0).max() == 0.0
    assert np.ptp(q_differ, axis=0).max() > 1e-6


def test_step_before_reset_is_an_error(env):
    with pytest.raises(RuntimeError, match="before reset"):
        RandomizedVmap(env, env.randomization_fn).step(None, None)


@pytest.mark.slow
def test_a_new_seed_reuses_the_compiled_training_epoch(tmp_path):
    """The training epoch compiled for seed 0 is loaded from JAX's persistent cache for seed 1:
    the randomized models are data, not constants of the program (with Brax's eager wrapper every
    seed compiled anew)."""
    script = textwrap.dedent(f"""
        import json, sys, jax
        jax.config.update("jax_compilation_cache_dir", {str(tmp_path / 'cache')!r})
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        from vian_jax._compat import ensure_brax_compat
        ensure_brax_compat()
        from vian_jax import config as config_lib
        from vian_jax.learn import ppo, tasks
        from vian_jax.motion.reference import sine_reference
        cfg = config_lib.compose(["preset=smoke"])
        env = tasks.make("gait", reference=sine_reference())
        out = ppo.train(env, cfg.ppo, seed=int(sys.argv[1]), randomization_fn=env.randomization_fn)
        print(json.dumps(out.timings))
    """)
    import json

    def entries() -> set:
        return {p.name for p in (tmp_path / "cache").iterdir()} if (tmp_path / "cache").exists() else set()

    timings = []
    for seed in (0, 1):
        res = subprocess.run([sys.executable, "-c", script, str(seed)], capture_output=True, text=True, timeout=900)
        assert res.returncode == 0, res.stderr[-3000:]
        timings.append(json.loads(res.stdout.strip().splitlines()[-1]))
        if seed == 0:
            first = entries()
    assert first, "nothing was written to the compilation cache"
    assert entries() == first, f"seed 1 compiled new programs: {sorted(entries() - first)}"
