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


# --------------------------------------------------------------------------------------------
# policy.onnx, written directly from the parameters (no JAX tracing: every JAX the package allows)


def _trained_like(distribution: str):
    """(params, env, cfg) of a small network with moved weights and fitted normalizer statistics."""
    env = FastEnv()
    cfg = TrainConfig(ppo=PPOConfig(policy_hidden=[16, 8], value_hidden=[8], policy_distribution=distribution,
                                    init_noise_std=0.3))
    _, (norm, policy, value) = policy_lib._template(env, cfg)
    policy = jax.tree.map(lambda x: x + 0.3 * jax.random.normal(jax.random.PRNGKey(3), x.shape), policy)
    obs = jax.random.normal(jax.random.PRNGKey(1), (64, env.observation_size)) * 3.0 + 1.5
    return (running_statistics.update(norm, obs), policy, value), env, cfg


@pytest.mark.parametrize("distribution", ["tanh_normal", "normal"])
def test_the_onnx_graph_is_the_mlp_behind_the_normalizer(distribution):
    """Plain ONNX operators only, and the JAX policy's actions within 1e-5 on the normalizer's range
    and far outside it (where tanh and Clip saturate)."""
    params, env, cfg = _trained_like(distribution)
    model = export.policy_graph(params, env, cfg)
    ops = {node.op_type for node in model.graph.node}
    expected = {"Sub", "Div", "Gemm", "Sigmoid", "Mul", "Clip"} | ({"Slice", "Tanh"} if distribution == "tanh_normal" else set())
    assert ops == expected
    assert model.opset_import[0].version == export.ONNX_OPSET
    obs = export.parity_observations(params, env, cfg, count=400)
    got = export.run_graph(model, obs)
    want = np.asarray(export.onnx_policy_fn(params, env, cfg)(obs))
    assert got.shape == want.shape == (400, env.action_size)
    assert np.abs(got - want).max() <= 1e-5
    assert np.ptp(got) > 0.1 and np.abs(got).max() <= 1.0


def test_the_reference_evaluator_gives_the_same_actions_as_onnxruntime():
    """Without onnxruntime the export checks its graph with onnx's own evaluator: the same numbers."""
    from onnx.reference import ReferenceEvaluator

    params, env, cfg = _trained_like("tanh_normal")
    model = export.policy_graph(params, env, cfg)
    obs = export.parity_observations(params, env, cfg, count=64)
    reference = ReferenceEvaluator(model).run(["action"], {"observation": obs})[0]
    np.testing.assert_allclose(reference, export.run_graph(model, obs), atol=1e-6)


def test_a_policy_with_nan_weights_is_one_error_naming_the_file_and_nothing_is_replaced(tmp_path):
    params, env, cfg = _trained_like("tanh_normal")
    (tmp_path / "policy.onnx").write_bytes(b"the good one")
    norm, policy, value = params
    bad = (norm, jax.tree.map(lambda x: x.at[(0,) * x.ndim].set(np.nan), policy), value)  # one per array: 6
    with pytest.raises(export.ExportError, match=r"policy/params.msgpack: 6 non-finite values in the policy network"):
        export.export_onnx_policy(tmp_path, bad, env, cfg, where="policy/params.msgpack")
    assert (tmp_path / "policy.onnx").read_bytes() == b"the good one"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.onnx"]


def test_a_graph_that_does_not_match_the_jax_policy_is_never_written(tmp_path, monkeypatch):
    params, env, cfg = _trained_like("normal")
    norm, policy, value = params
    other = (norm, jax.tree.map(lambda x: x * 1.01, policy), value)  # a graph of slightly other weights
    real_graph = export.policy_graph
    monkeypatch.setattr(export, "policy_graph", lambda p, e, c: real_graph(other, e, c))
    with pytest.raises(export.ExportError, match=r"run/policy/params.msgpack: the ONNX graph differs from the JAX"
                                                 r" policy by .* expected at most 1e-05; policy.onnx not written"):
        export.export_onnx_policy(tmp_path, params, env, cfg, where="run/policy/params.msgpack")
    assert list(tmp_path.iterdir()) == []


def test_a_write_that_fails_leaves_the_old_policy_onnx(tmp_path, monkeypatch):
    """A full disk while saving: the old file stays and no partial file is left."""
    import onnx

    params, env, cfg = _trained_like("tanh_normal")
    (tmp_path / "policy.onnx").write_bytes(b"the good one")

    def full_disk(model, path):
        with open(path, "wb") as f:
            f.write(b"cut")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(onnx, "save", full_disk)
    with pytest.raises(OSError, match="No space left"):
        export.export_onnx_policy(tmp_path, params, env, cfg)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.onnx"]
    assert (tmp_path / "policy.onnx").read_bytes() == b"the good one"
