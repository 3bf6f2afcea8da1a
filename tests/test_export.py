"""The NumPy-only exported policy equals the JAX policy, for both Brax action distributions."""

import jax
import numpy as np
import pytest
from brax.envs.fast import Fast
from brax.training.acme import running_statistics

from vian_jax.config import PPOConfig, TrainConfig
from vian_jax.learn import export
from vian_jax.learn import policy as policy_lib


class FastEnv(Fast):
    """Brax's tiny test env with a control period, as the export records one."""

    dt = 0.02


@pytest.mark.parametrize("distribution", ["tanh_normal", "normal"])
def test_numpy_policy_matches_jax(tmp_path, distribution):
    env = FastEnv()
    cfg = TrainConfig(ppo=PPOConfig(policy_hidden=[16, 8], value_hidden=[8], policy_distribution=distribution,
                                    init_noise_std=0.3))
    net, (norm, policy, value) = policy_lib._template(env, cfg)
    policy = jax.tree.map(lambda x: x + 0.3 * jax.random.normal(jax.random.PRNGKey(3), x.shape), policy)
    obs = jax.random.normal(jax.random.PRNGKey(1), (64, env.observation_size)) * 3.0
    norm = running_statistics.update(norm, obs)
    params = (norm, policy, value)
    policy_lib.save_params(tmp_path / "policy", params, env)
    loaded = policy_lib.load_params(tmp_path / "policy", env, cfg)
    want, _ = policy_lib.make_jax_policy(loaded, env, cfg, deterministic=True)(obs, jax.random.PRNGKey(2))
    export.export_numpy_policy(tmp_path, params, env, cfg)
    got = export.NumpyPolicy(tmp_path / "policy_export.npz")(np.asarray(obs))
    want = np.asarray(want) if distribution == "tanh_normal" else np.clip(np.asarray(want), -1, 1)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(got).max() <= 1.0


def test_bad_distribution_is_an_error():
    from vian_jax.config import validate

    with pytest.raises(ValueError, match="policy_distribution"):
        validate(TrainConfig(ppo=PPOConfig(policy_distribution="beta")))
