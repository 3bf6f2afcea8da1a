"""Batched envs with one randomized model each, the models made inside the traced program.

Brax's `DomainRandomizationVmapWrapper` computes the randomized models eagerly, when the wrapper is
made, and its `step` closes over them: every compiled program that steps the env then holds all
the models as constants. That makes the program depend on the seed (JAX's persistent compilation
cache misses for every new seed or evaluation seed) and larger to compile. `RandomizedVmap` makes
the models in `reset`, from keys the caller passes, and carries each env's randomized fields in its
state (`state.info["randomized_model"]`), so the models are data: the same compiled program serves
every seed. Within an env, the model is the same for its whole life (also across Brax's automatic
resets, as with Brax's wrapper).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import AutoResetWrapper, EpisodeWrapper, VmapWrapper

INFO_KEY = "randomized_model"


def _is_none(x: Any) -> bool:
    return x is None


class RandomizedVmap(Wrapper):
    """Vectorizes `env` with one model per env from `randomization_fn(model, rng) -> (models, in_axes)`
    (Brax's form: `rng` holds one key per env; `in_axes` marks the batched fields with 0).

    `reset(rng)` takes the reset keys, shape (n, 2), and the model keys, the same shape, side by side
    as (n, 4) (`reset_keys(...)` makes them), so that the outer wrappers see n envs.
    """

    def __init__(self, env: Env, randomization_fn: Callable[[Any, jax.Array], tuple[Any, Any]]):
        super().__init__(env)
        self._randomization_fn = randomization_fn
        self._in_axes = None

    def _randomized_leaves(self, models: Any, in_axes: Any) -> tuple[list[int], list[Any]]:
        axes = jax.tree.leaves(in_axes, is_leaf=_is_none)
        leaves = jax.tree.leaves(models, is_leaf=_is_none)
        index = [i for i, a in enumerate(axes) if a is not None]
        return index, [leaves[i] for i in index]

    def _model(self, randomized: tuple) -> Any:
        """The env's model with the randomized fields of one env (inside the vmap) put in."""
        base = self.env.unwrapped.sys
        leaves, treedef = jax.tree.flatten(base, is_leaf=_is_none)
        index, _ = self._randomized_leaves(base, self._in_axes)
        for i, value in zip(index, randomized):
            leaves[i] = value
        return jax.tree.unflatten(treedef, leaves)

    def _with_model(self, randomized: tuple, fn: Callable, *args):
        env = self.env.unwrapped
        old = env.sys
        try:
            env.sys = self._model(randomized)
            return fn(*args)
        finally:
            env.sys = old

    def reset(self, rng: jax.Array) -> State:
        reset_keys, model_keys = rng[..., :2], rng[..., 2:]
        models, in_axes = self._randomization_fn(self.env.unwrapped.sys, model_keys)
        self._in_axes = in_axes  # static: which fields are batched (the same at every trace)
        _, randomized = self._randomized_leaves(models, in_axes)
        randomized = tuple(randomized)

        def reset_one(r, k):
            state = self._with_model(r, self.env.reset, k)
            return state.replace(info={**state.info, INFO_KEY: r})

        return jax.vmap(reset_one)(randomized, reset_keys)

    def randomized_fields(self, state: State) -> dict[str, Any]:
        """The randomized model fields that `state` carries, by name (e.g. ``geom_size``), batched as the state is."""
        return dict(zip(self._randomized_names(), state.info[INFO_KEY]))

    def with_randomized_fields(self, state: State, fields: dict[str, Any]) -> State:
        """`state` carrying `fields` (as `randomized_fields` gives them, values changed) as its models."""
        carried = tuple(fields[name] for name in self._randomized_names())
        return state.replace(info={**state.info, INFO_KEY: carried})

    def _randomized_names(self) -> list[str]:
        if self._in_axes is None:
            raise RuntimeError("RandomizedVmap: the models are made by reset; none yet")
        paths = jax.tree_util.tree_flatten_with_path(self._in_axes, is_leaf=_is_none)[0]
        return [str(getattr(path[-1], "name", path[-1])) for path, axis in paths if axis is not None]

    def step(self, state: State, action: jax.Array) -> State:
        if self._in_axes is None:
            raise RuntimeError("RandomizedVmap.step before reset: reset makes the models")

        def step_one(s, a):
            out = self._with_model(s.info[INFO_KEY], self.env.step, s, a)
            return out.replace(info={**out.info, INFO_KEY: s.info[INFO_KEY]})  # whatever the env does with info

        return jax.vmap(step_one)(state, action)


def reset_keys(reset_keys: jax.Array, model_keys: jax.Array) -> jax.Array:
    """The key argument of `RandomizedVmap.reset`: reset keys and model keys, each (n, 2), as (n, 4)."""
    import jax.numpy as jnp

    return jnp.concatenate([reset_keys, model_keys], axis=-1)


def wrap_for_training(env: Env, episode_length: int, randomization_fn: Callable | None = None) -> Wrapper:
    """Brax's `envs.training.wrap` (vmap, episode length, automatic reset), with `RandomizedVmap` in
    place of Brax's eager domain-randomization wrapper when `randomization_fn` is given."""
    env = VmapWrapper(env) if randomization_fn is None else RandomizedVmap(env, randomization_fn)
    return AutoResetWrapper(EpisodeWrapper(env, episode_length, 1))
