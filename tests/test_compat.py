"""Brax 0.14.2 PPO on current JAX (jax.device_put_replicated was removed in 0.10)."""

import jax
import jax.numpy as jnp
import numpy as np

from vian_jax._compat import device_put_replicated, ensure_brax_compat


def test_device_put_replicated_stacks_one_copy_per_device():
    devices = jax.local_devices()
    tree = {"a": jnp.arange(3.0), "b": (jnp.ones((2, 2)), 7)}
    out = device_put_replicated(tree, devices)
    assert out["a"].shape == (len(devices), 3)
    assert out["b"][0].shape == (len(devices), 2, 2)
    assert out["b"][1].shape == (len(devices),)
    np.testing.assert_array_equal(np.asarray(out["a"][0]), np.arange(3.0))
    # pmap consumes it like the old function's result.
    summed = jax.pmap(lambda t: t["a"].sum() + t["b"][1])(out)
    np.testing.assert_allclose(np.asarray(summed), np.full(len(devices), 10.0))


def test_brax_ppo_trains_on_current_jax():
    ensure_brax_compat()
    from brax import envs
    from brax.training.agents.ppo import train as ppo

    env = envs.get_environment("fast")
    make_policy, params, metrics = ppo.train(
        environment=env,
        num_timesteps=2_000,
        episode_length=50,
        num_envs=8,
        batch_size=8,
        num_minibatches=2,
        unroll_length=5,
        num_updates_per_batch=1,
        num_evals=2,
        num_eval_envs=4,
        seed=0,
    )
    assert "eval/episode_reward" in metrics
    flat = jax.tree_util.tree_leaves(params)
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in flat)


def test_the_running_versions_are_in_the_declared_ranges():
    """pyproject's ranges are the tested ones: the suite fails where it runs on a Python, JAX, MuJoCo,
    MJX or Brax outside them (CI's Python 3.11, the GPU machine's Python 3.12)."""
    import platform
    import tomllib
    from importlib import metadata
    from pathlib import Path

    from packaging.requirements import Requirement
    from packaging.specifiers import SpecifierSet

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    assert platform.python_version() in SpecifierSet(project["requires-python"])
    declared = {Requirement(r).name: Requirement(r).specifier for r in project["dependencies"]}
    for name in ("jax", "mujoco", "mujoco-mjx", "brax"):
        assert declared[name], f"{name}: no version range declared"
        assert metadata.version(name) in declared[name], (name, metadata.version(name), str(declared[name]))


def test_the_shim_is_needed_on_the_declared_jax():
    """Brax 0.14.2's PPO calls jax.device_put_replicated, which every JAX of the declared range lacks
    (checked in a fresh interpreter: nothing here has installed the shim there)."""
    import os
    import subprocess
    import sys

    code = "import jax; print(hasattr(jax, 'device_put_replicated'))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr[-2000:]
