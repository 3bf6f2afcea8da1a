"""The epoch-driven Brax PPO loop: batch arithmetic, checkpoints with optimizer state, resume, NaN guard."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax import envs
from brax.envs.wrappers.training import Wrapper

from vian_jax.config import PPOConfig
from vian_jax.learn import ppo

TINY = dict(
    num_envs=8, episode_length=20, unroll_length=4, batch_size=8, num_minibatches=2,
    num_updates_per_batch=1, policy_hidden=[8], value_hidden=[8],
)


def tiny(**kw) -> PPOConfig:
    return PPOConfig(**{**TINY, **kw})


def test_layout_matches_brax_arithmetic():
    cfg = PPOConfig(num_timesteps=10_000_000, num_envs=8192, batch_size=256, num_minibatches=32, unroll_length=20, num_epochs=10)
    lay = ppo.layout(cfg, local_device_count=2)
    assert lay.envs_per_device == 4096
    assert lay.unrolls_per_step == 1
    assert lay.env_steps_per_training_step == 256 * 32 * 20
    assert lay.training_steps_per_epoch == 7  # ceil(ceil(1e7 / 163840) / 10) = ceil(62 / 10)
    assert lay.total_env_steps >= cfg.num_timesteps
    assert ppo.layout(cfg, 4, process_count=2).envs_per_device == 1024
    with pytest.raises(ValueError, match="multiple of the device count 3"):
        ppo.layout(cfg, 3)
    with pytest.raises(ValueError, match="batch_size"):
        ppo.layout(PPOConfig(num_envs=100, batch_size=16, num_minibatches=2), 1)


def test_checkpoint_resume_restores_optimizer_state(tmp_path):
    env = envs.get_environment("fast")
    reports = []
    first = ppo.train(env, tiny(num_timesteps=2 * 64, num_epochs=2), seed=3, checkpoint_dir=tmp_path, on_epoch=reports.append)
    assert [r.epoch for r in reports] == [1, 2]
    assert first.env_steps == 2 * 64
    assert all(np.isfinite(r.steps_per_second) and r.steps_per_second > 0 for r in reports)
    assert "episode/sum_reward" in reports[-1].metrics or reports[-1].metrics["episode/count"] == 0

    ck = ppo.Checkpointer(tmp_path)
    assert ck.latest_step() == 128
    saved = ck.restore(ppo.restore_template(_template(env), jax.random.PRNGKey(0)))
    adam_mu = saved["state"].optimizer_state[1].inner_state[0].mu  # (clip, inject_hyperparams(adam)): the adaptive rate's
    assert float(saved["state"].optimizer_state[1].hyperparams["learning_rate"]) > 0
    assert any(float(jnp.abs(x).sum()) > 0 for x in jax.tree.leaves(adam_mu)), "optimizer moments were not saved"
    np.testing.assert_allclose(
        np.asarray(jax.tree.leaves(saved["state"].params.policy)[0]), np.asarray(jax.tree.leaves(first.params[1])[0])
    )

    resumed = []
    out = ppo.train(env, tiny(num_timesteps=4 * 64, num_epochs=4), seed=3, checkpoint_dir=tmp_path, resume=True, on_epoch=resumed.append)
    assert [r.epoch for r in resumed] == [3, 4]
    assert out.env_steps == 4 * 64
    assert ppo.Checkpointer(tmp_path).latest_step() == 256


def _template(env):
    """A training state of the right structure, to restore a checkpoint into."""
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    cfg = tiny()
    net = ppo.make_networks(state.obs.shape[-1], env.action_size, cfg)
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import losses as ppo_losses
    params = ppo_losses.PPONetworkParams(policy=net.policy_network.init(jax.random.PRNGKey(0)),
                                         value=net.value_network.init(jax.random.PRNGKey(1)))
    return ppo.TrainingState(optimizer_state=ppo._optimizer(cfg).init(params), params=params,
                             normalizer_params=running_statistics.init_state(specs.Array((state.obs.shape[-1],), jnp.float32)))


class NaNRewardAfter(Wrapper):
    """Feeds a NaN reward once the episode's step counter passes `after` (a corrupt simulation)."""

    def __init__(self, env, after: int):
        super().__init__(env)
        self.after = after

    def reset(self, rng):
        state = self.env.reset(rng)
        state.info["nan_t"] = jnp.zeros(())
        return state

    def step(self, state, action):
        t = state.info["nan_t"] + 1
        state = self.env.step(state, action)
        state.info["nan_t"] = t
        return state.replace(reward=jnp.where(t > self.after, jnp.nan, state.reward))


class ConstantReward(Wrapper):
    """Reward `value` on every step."""

    def __init__(self, env, value: float):
        super().__init__(env)
        self.value = value

    def step(self, state, action):
        state = self.env.step(state, action)
        return state.replace(reward=jnp.full_like(state.reward, self.value))


def test_reward_per_step_counts_every_transition():
    # 20-step episodes (no termination in "fast"): every ended episode has 20 steps; the mean over
    # transitions also counts the steps of episodes still running at the epoch's end.
    env = ConstantReward(envs.get_environment("fast"), 0.5)
    reports = []
    ppo.train(env, tiny(num_timesteps=2 * 64 * 8, num_epochs=2), seed=0, on_epoch=reports.append)
    for r in reports:
        assert r.metrics["rollout/reward_per_step"] == pytest.approx(0.5)
        assert r.metrics["episode/sum_reward"] == pytest.approx(20 * 0.5)  # ended episodes only
        assert r.metrics["episode/length"] == pytest.approx(20)


def test_nan_guard_stops_and_keeps_last_good_checkpoint(tmp_path):
    env = NaNRewardAfter(envs.get_environment("fast"), after=40)
    with pytest.raises(ppo.TrainingDivergedError, match="non-finite parameters.*last good checkpoint") as err:
        ppo.train(env, tiny(num_timesteps=6 * 64, num_epochs=6, episode_length=1000), seed=0, checkpoint_dir=tmp_path)
    ck = ppo.Checkpointer(tmp_path)
    assert ck.latest_step() is not None, str(err.value)
    restored = ck.restore(ppo.restore_template(_template(envs.get_environment("fast")), jax.random.PRNGKey(0)))
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(restored["state"].params))


@pytest.mark.slow
def test_two_virtual_devices_train_same_shapes():
    """Brax-style pmap over 2 (virtual CPU) devices: same parameter shapes, finite, steps as configured."""
    code = textwrap.dedent(
        """
        import jax, numpy as np
        from brax import envs
        from vian_jax.config import PPOConfig
        from vian_jax.learn import ppo
        assert jax.local_device_count() == 2, jax.devices()
        cfg = PPOConfig(num_envs=8, episode_length=20, unroll_length=4, batch_size=8, num_minibatches=2,
                        num_updates_per_batch=1, policy_hidden=[8], value_hidden=[8], num_timesteps=128, num_epochs=2)
        lay = ppo.layout(cfg, jax.local_device_count())
        assert lay.envs_per_device == 4 and lay.device_count == 2
        out = ppo.train(envs.get_environment("fast"), cfg, seed=0)
        shapes = [tuple(x.shape) for x in jax.tree.leaves(out.params[1])]
        assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(out.params))
        print("SHAPES", shapes, out.env_steps)
        """
    )
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [l for l in proc.stdout.splitlines() if l.startswith("SHAPES")][0]
    assert line.endswith(" 128")
    single = ppo.train(envs.get_environment("fast"), tiny(num_timesteps=128, num_epochs=2), seed=0)
    assert line.split(" ", 1)[1].rsplit(" ", 1)[0] == str([tuple(x.shape) for x in jax.tree.leaves(single.params[1])])


def test_normal_distribution_with_small_initial_noise_trains():
    out = ppo.train(envs.get_environment("fast"), tiny(num_timesteps=128, num_epochs=2, policy_distribution="normal",
                                                       init_noise_std=0.3), seed=0)
    assert out.env_steps == 128
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(out.params))


def _rates(reports):
    return [r.metrics["loss/learning_rate"] for r in reports]


def test_adaptive_kl_schedule_moves_the_rate_with_the_kl_and_constant_keeps_it():
    env = envs.get_environment("fast")
    runs = {}
    for name, kw in {"constant": dict(learning_rate_schedule="constant"),
                     "kl_too_high": dict(desired_kl=1e-9),  # every minibatch's KL is above 2e-9: the rate falls
                     "kl_too_low": dict(desired_kl=1e3)}.items():  # and below 500: the rate rises
        reports = []
        ppo.train(env, tiny(num_timesteps=2 * 64, num_epochs=2, learning_rate=1e-3, **kw), seed=0, on_epoch=reports.append)
        runs[name] = reports
    assert _rates(runs["constant"]) == pytest.approx([1e-3, 1e-3])
    # 2 training steps x 2 minibatches: each minibatch divides (multiplies) by 1.5 within [1e-5, 1e-2]
    low, high = _rates(runs["kl_too_high"]), _rates(runs["kl_too_low"])
    assert low[1] < low[0] < 1e-3 and low[1] >= 1e-5, low
    assert 1e-3 < high[0] < high[1] <= 1e-2, high
    for r in runs["constant"] + runs["kl_too_high"]:
        m = r.metrics
        assert 0.0 <= m["loss/clip_fraction"] <= 1.0
        assert np.isfinite(m["loss/entropy"]) and m["loss/kl_max"] >= m["loss/kl_mean"] >= 0.0


def test_the_best_scored_epoch_is_kept_and_survives_resume(tmp_path):
    env = envs.get_environment("fast")
    seen = {}
    scores = {1: 1.0, 2: 3.0, 3: 3.0, 4: 0.5}  # ties go to the later epoch: epoch 3

    def select(report, params):
        seen[report.epoch] = jax.device_get(params)
        return scores.get(report.epoch)

    cfg = tiny(num_timesteps=4 * 64, num_epochs=4, checkpoint_every=1)
    out = ppo.train(env, cfg, seed=1, checkpoint_dir=tmp_path, select=select)
    assert out.best == {"epoch": 3, "env_steps": 3 * 64, "score": 3.0}
    _assert_same(out.params, seen[3])
    _assert_same(out.last_params, seen[4])
    assert not np.allclose(jax.tree.leaves(seen[3][1])[0], jax.tree.leaves(seen[4][1])[0])

    # resumed from the checkpoint of epoch 4 (which holds the best of epochs 1-4) to 6 epochs: a lower score
    # does not replace it, a higher one does
    scores.update({5: 2.0, 6: 2.5})
    longer = tiny(num_timesteps=6 * 64, num_epochs=6, checkpoint_every=1)
    again = ppo.train(env, longer, seed=1, checkpoint_dir=tmp_path, resume=True, select=select)
    assert again.best["epoch"] == 3
    _assert_same(again.params, seen[3])
    scores.update({7: 9.0})
    third = ppo.train(env, tiny(num_timesteps=7 * 64, num_epochs=7, checkpoint_every=1), seed=1, checkpoint_dir=tmp_path,
                      resume=True, select=select)
    assert third.best == {"epoch": 7, "env_steps": 7 * 64, "score": 9.0}


def test_without_a_score_the_last_policy_is_kept():
    out = ppo.train(envs.get_environment("fast"), tiny(num_timesteps=2 * 64, num_epochs=2), seed=0,
                    select=lambda report, params: None)
    assert out.best == {"epoch": 2, "env_steps": 128, "score": None}
    _assert_same(out.params, out.last_params)


def test_checkpoints_every_n_epochs_the_last_and_where_a_stop_comes(tmp_path):
    env = envs.get_environment("fast")
    ppo.train(env, tiny(num_timesteps=5 * 64, num_epochs=5, checkpoint_every=2), seed=0, checkpoint_dir=tmp_path / "a")
    assert sorted(ppo.Checkpointer(tmp_path / "a").manager.all_steps()) == [2 * 64, 4 * 64, 5 * 64]

    def stop_at_3(report):
        if report.epoch == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ppo.train(env, tiny(num_timesteps=5 * 64, num_epochs=5, checkpoint_every=2), seed=0, checkpoint_dir=tmp_path / "b",
                  on_epoch=stop_at_3)
    assert sorted(ppo.Checkpointer(tmp_path / "b").manager.all_steps()) == [2 * 64, 3 * 64]


def test_layout_runs_no_epoch_past_the_steps_asked_for():
    # 184 training steps in epochs of ceil(184 / 50) = 4: 46 epochs, not 50 (200 steps, 9 % more)
    cfg = PPOConfig(num_timesteps=30_000_000, num_epochs=50)
    lay = ppo.layout(cfg, 1)
    assert (lay.training_steps_per_epoch, lay.num_epochs) == (4, 46)
    assert cfg.num_timesteps <= lay.total_env_steps < cfg.num_timesteps + lay.env_steps_per_training_step


def _assert_same(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
