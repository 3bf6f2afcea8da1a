"""A trained policy's parameters: the network they fit, saving and loading them, and the JAX policy.

`policy/params.msgpack` holds Brax PPO's (normalizer, policy, value) parameters and
`policy/network.json` the observation and action sizes. The network is rebuilt from the run's
configuration (`cfg.ppo`) and the env's sizes, so loading needs both. Training saves here
(vian_jax.learn.train); evaluation, video and export load through vian_jax.learn.runs.
"""

from __future__ import annotations

import functools
import json
import weakref
from pathlib import Path

import flax.serialization
import jax
import jax.numpy as jnp
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import networks as ppo_networks

from vian_jax.config import TrainConfig
from vian_jax.learn import ppo


def obs_size_of(env):
    """Observation size(s) of `env` without running it (dict obs give a dict of shapes)."""
    obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs
    size = jax.tree.map(lambda x: x.shape, obs)
    return size[0] if isinstance(size, tuple) and len(size) == 1 else size


def _template(env, cfg):
    """The run's PPO networks and a parameter tree of their shapes (what msgpack restores into)."""
    obs_size = obs_size_of(env)
    net = ppo.make_networks(obs_size, env.action_size, cfg.ppo)
    spec = jax.tree.map(lambda s: specs.Array(s, jnp.dtype("float32")), obs_size, is_leaf=lambda x: isinstance(x, tuple))
    return net, (
        running_statistics.init_state(spec),
        net.policy_network.init(jax.random.PRNGKey(0)),
        net.value_network.init(jax.random.PRNGKey(0)),
    )


def as_loaded(params: tuple) -> tuple:
    """`params` (on a device or the host) as `load_params` gives them: NumPy arrays, float32 where
    floating, so that a policy of them runs in the programs compiled for a loaded one."""
    import numpy as np

    def one(x):
        x = np.asarray(jax.device_get(x))
        return x.astype(np.float32) if np.issubdtype(x.dtype, np.floating) else x

    return jax.tree.map(one, params)


def template_params(env, cfg: TrainConfig) -> tuple:
    """Parameters of the run's network (fixed initial values) as `load_params` gives a trained policy's:
    the same tree, shapes and types (NumPy arrays, float32 where floating)."""
    return as_loaded(_template(env, cfg)[1])


def save_params(directory: str | Path, params: tuple, env) -> None:
    """Writes `directory`/params.msgpack and network.json (the sizes the network was built for)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "params.msgpack").write_bytes(flax.serialization.to_bytes(jax.device_get(params)))
    (directory / "network.json").write_text(
        json.dumps({"observation_size": obs_size_of(env), "action_size": env.action_size}, indent=2)
    )


def load_params(directory: str | Path, env, cfg: TrainConfig) -> tuple:
    """The parameters in `directory`/params.msgpack; FileNotFoundError or ValueError naming the file."""
    path = Path(directory) / "params.msgpack"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no trained policy (did the run finish training?)")
    _, template = _template(env, cfg)
    try:
        return flax.serialization.from_bytes(template, path.read_bytes())
    except (ValueError, KeyError, TypeError) as err:  # msgpack's decode errors, or a tree of another network
        raise ValueError(f"{path}: not a readable policy for this run's network ({type(err).__name__}: {err});"
                         " the file is damaged or from another configuration") from None


def make_jax_policy(params: tuple, env, cfg: TrainConfig, deterministic: bool = True):
    """Brax's inference function `policy(obs, key) -> (action, extras)` for `params`, as a
    `jax.tree_util.Partial` holding the parameters: a jitted function that takes it as an argument
    gets the parameters as data (its compiled program serves every policy of this network)."""
    return jax.tree_util.Partial(_inference_fn(env, cfg, deterministic), params)


# The inference function of each env's network, by (ppo configuration, deterministic): one object per
# network, so that two policies of one network have the same tree structure (a compiled rollout of
# one runs the other: vian_jax.sim.rollout.precompile).
_INFERENCE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _inference_fn(env, cfg: TrainConfig, deterministic: bool):
    per_env = _INFERENCE.setdefault(env, {})
    key = (repr(cfg.ppo), bool(deterministic))
    if key not in per_env:
        net, _ = _template(env, cfg)
        per_env[key] = functools.partial(_inference, ppo_networks.make_inference_fn(net), bool(deterministic))
    return per_env[key]


def _inference(make_policy, deterministic: bool, params: tuple, obs, key):
    return make_policy(params, deterministic=deterministic)(obs, key)
