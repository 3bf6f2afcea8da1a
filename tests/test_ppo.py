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
    saved = ck.restore({"state": _template(env), "key": jax.random.PRNGKey(0), "env_steps": np.int64(0), "epoch": np.int64(0)})
    adam_mu = saved["state"].optimizer_state[1][0].mu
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
    import optax

    params = ppo_losses.PPONetworkParams(policy=net.policy_network.init(jax.random.PRNGKey(0)),
                                         value=net.value_network.init(jax.random.PRNGKey(1)))
    opt = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.learning_rate))
    return ppo.TrainingState(optimizer_state=opt.init(params), params=params,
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
    restored = ck.restore({"state": _template(envs.get_environment("fast")), "key": jax.random.PRNGKey(0),
                           "env_steps": np.int64(0), "epoch": np.int64(0)})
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
