"""Every registered task with its randomization, batched as training steps it, compiled once per test session.

tests/test_randomize.py, tests/test_backflip.py and tests/test_wrappers.py step the tasks' randomized
envs through `vian_jax.sim.envs.wrappers.wrap_for_training`, the wrappers `vian_jax.learn.ppo` trains
with: one randomized model per env, made inside the traced reset from keys the caller passes (so the
models are data of the program, not constants), Brax's episode limit (`EPISODE` steps) and automatic
reset, a batch of `BATCH` envs. The jitted reset and step come from here, so that all three files run
the same two programs per task: the first file compiles them (about a minute on 2 CPU cores), the
session's JAX compilation cache (tests/conftest.py) serves them to the files in the other process,
and in one process they are compiled once. Each file draws its own reset keys, model keys and actions;
none changes the env. A file that needs another env or batch compiles its own.
"""

from __future__ import annotations

import dataclasses
import functools

import jax

from vian_jax import tasks
from vian_jax.sim.envs.wrappers import reset_keys, wrap_for_training

#: envs per batch
BATCH = 4
#: Brax's episode limit [control steps]: a 50-step rollout restarts every env at least twice
EPISODE = 20


@dataclasses.dataclass(frozen=True)
class Randomized:
    """A task's env (`tasks.make(task)`, its paper randomization on), wrapped, and the jitted wrapped
    reset(keys (BATCH, 4): `keys`) and step(state, actions (BATCH, action_size))."""

    env: object
    wrapped: object
    reset: object
    step: object


@functools.cache
def randomized(task: str) -> Randomized:
    """The shared programs of `task` (made and jitted once per process)."""
    env = tasks.make(task)
    assert env.randomization_fn is not None, f"{task}: its default config has randomization off"
    wrapped = wrap_for_training(env, EPISODE, env.randomization_fn)
    return Randomized(env, wrapped, jax.jit(wrapped.reset), jax.jit(wrapped.step))


def keys(reset_seed: int, model_seed: int) -> jax.Array:
    """The reset's argument: BATCH reset keys from `reset_seed` and BATCH model keys from `model_seed`."""
    return reset_keys(jax.random.split(jax.random.PRNGKey(reset_seed), BATCH),
                      jax.random.split(jax.random.PRNGKey(model_seed), BATCH))
