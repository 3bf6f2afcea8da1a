"""RandomizedVmap: one randomized model per env, made inside the traced reset (no seed in the program)."""

import json
import os
import secrets
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import shared_envs
from smoke_run import smoke_run_dir

from vian_jax.learn import runs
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
def test_a_new_seed_reuses_the_compiled_training_epoch(tmp_path_factory):
    """The training epoch compiled for seed 0 is loaded from JAX's persistent cache for a new seed:
    the randomized models are data, not constants of the program (with Brax's eager wrapper every
    seed compiled anew).

    Seed 0 is the session's shared smoke run (tests/smoke_run.py, ``python -m vian_jax.train gait=horse
    preset=smoke``), whose programs are in the run's `compilation_cache`. A subprocess rebuilds its env
    from the run folder as the training command does (`vian_jax.learn.runs`; where that command changes how
    it builds the env or calls `ppo.train`, this rebuild follows), trains it with `ppo.train`
    at a seed drawn here, on that cache, and counts the programs of 5 s or more that it compiled and
    wrote there (JAX's monitoring events). The seed is new to every session: a cache kept between
    sessions then never holds a seed's programs from an earlier run."""
    run_dir = smoke_run_dir(tmp_path_factory)
    cfg = runs.load_config(run_dir)
    assert cfg.compilation_cache, f"{run_dir / 'config.yaml'}: compilation_cache is null; the test reads the run's cache"
    seed = cfg.seed + 1 + secrets.randbelow(2**30)
    script = textwrap.dedent("""
        import json, logging, sys, jax
        events, written = [], []
        jax.monitoring.register_event_listener(lambda event, **_: events.append(event))

        class Written(logging.Handler):  # the names of the programs written (JAX's debug line)
            def emit(self, record):
                if record.getMessage().startswith("Writing "):
                    written.append(record.getMessage().split()[1])

        log = logging.getLogger("jax._src.compilation_cache")
        log.setLevel(logging.DEBUG)
        log.addHandler(Written())
        from vian_jax._compat import ensure_brax_compat
        ensure_brax_compat()
        from vian_jax.learn import ppo, runs
        run_dir, seed = sys.argv[1], int(sys.argv[2])
        cfg = runs.load_config(run_dir)
        runs.use_compilation_cache(cfg.compilation_cache)
        # written (and counted) only what takes 5 s or more to compile: the training epoch and the env's
        # programs, not JAX's small helpers, which the cache holds only where they took 0.5 s that day
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 5.0)
        env = runs.make_env(cfg, runs.load_reference(run_dir))
        ppo.train(env, cfg.ppo, seed=seed, randomization_fn=runs.make_randomization_fn(env))
        print(json.dumps({"hits": events.count("/jax/compilation_cache/cache_hits"),
                          "writes": events.count("/jax/compilation_cache/cache_misses"), "written": written}))
    """)
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    res = subprocess.run([sys.executable, "-c", script, str(run_dir), str(seed)], capture_output=True, text=True,
                         timeout=900, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["hits"] > 0, f"seed {seed}: nothing was loaded from {cfg.compilation_cache}"
    assert out["writes"] == 0, f"seed {seed} compiled new programs: {out['written']}"
