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
    """The parameters in `directory`/params.msgpack; FileNotFoundError or ValueError naming the file.

    They must be those of the network the run's configuration (`cfg.ppo`) and `env` imply: the sizes
    in network.json, then the shape of every parameter, then finite values (a diverged or damaged
    policy is refused, :func:`check_finite`); each mismatch is one ValueError naming the file, the
    parameter and what was expected."""
    path = Path(directory) / "params.msgpack"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no trained policy (did the run finish training?)")
    _check_network_sizes(Path(directory) / "network.json", env)
    _, template = _template(env, cfg)
    try:
        params = flax.serialization.from_bytes(template, path.read_bytes())
    except (ValueError, KeyError, TypeError) as err:  # msgpack's decode errors, or a tree of another network
        raise ValueError(f"{path}: not a readable policy for this run's network ({type(err).__name__}: {err});"
                         " the file is damaged or from another configuration") from None
    _check_shapes(path, params, template)
    check_finite(params, path)
    return params


def check_finite(params: tuple, where: str | Path, error: type[ValueError] = ValueError) -> None:
    """`error` naming `where` when any normalizer or policy parameter is not finite (the export raises
    its ExportError through `vian_jax.learn.export.check_finite_policy`)."""
    import numpy as np

    for name, tree in (("observation normalizer", params[0]), ("policy network", params[1])):
        leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(tree))]
        bad = sum(int(np.size(x) - np.isfinite(x).sum()) for x in leaves if np.issubdtype(x.dtype, np.floating))
        if bad:
            raise error(f"{where}: {bad} non-finite values in the {name}'s parameters; expected finite weights"
                        " (a diverged or damaged policy is not used)")


def _check_network_sizes(path: Path, env) -> None:
    """ValueError naming network.json's field when the sizes the policy was built for are not `env`'s."""
    if not path.exists():
        return  # (written beside every policy; params.msgpack's shapes are checked in any case)
    try:
        recorded = json.loads(path.read_text())
        fields = {"observation_size": recorded["observation_size"], "action_size": recorded["action_size"]}
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: not a readable network record ({type(err).__name__}: {err})") from None
    expected = {"observation_size": obs_size_of(env), "action_size": env.action_size}
    for name, value in fields.items():
        want = json.loads(json.dumps(expected[name]))  # (tuples as the JSON lists they were written as)
        if value != want:
            raise ValueError(f"{path}: {name} {value}, but the run's configuration builds an env with {want}; the policy"
                             " was trained with other settings (config.yaml was changed, or an override changes them)")


def _check_shapes(path: Path, params: tuple, template: tuple) -> None:
    """ValueError naming the first parameter of `params` whose shape is not the template's (the network
    `cfg.ppo` builds: flax restores another network's arrays without a word)."""
    got = jax.tree_util.tree_flatten_with_path(params)[0]
    want = jax.tree_util.tree_flatten_with_path(template)[0]
    if len(got) != len(want):
        raise ValueError(f"{path}: {len(got)} parameter arrays, the run's network (config.yaml's ppo) has {len(want)};"
                         " the policy is from another configuration")
    parts = ("observation normalizer", "policy network", "value network")
    for (key_path, leaf), (_, expected) in zip(got, want):
        if tuple(jax.numpy.shape(leaf)) != tuple(jax.numpy.shape(expected)):
            part = parts[key_path[0].idx] if hasattr(key_path[0], "idx") and key_path[0].idx < 3 else "parameters"
            where = jax.tree_util.keystr(key_path[1:])
            raise ValueError(f"{path}: the {part}'s {where} has shape {tuple(jax.numpy.shape(leaf))}, the network of the"
                             f" run's configuration (config.yaml's ppo.policy_hidden, ppo.value_hidden and the env's sizes)"
                             f" expects {tuple(jax.numpy.shape(expected))}; the policy is from another configuration")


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
