"""Batched trials of a policy in an env: jitted scans over chunks of control steps, one model per trial.

Shared by the tasks' evaluation protocols (vian_jax.learn.tasks); it knows nothing of any task: what is
recorded per step is the caller's `trace`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers.training import VmapWrapper


def _no_trace(first, nxt) -> dict:
    return {}


def rollout(env, policy, rng, num_trials: int, num_steps: int, randomization_fn=None, trace=_no_trace, *,
            until=None, chunk: int = 250) -> dict:
    """Runs `num_trials` trials for up to `num_steps` control steps; returns per-step arrays (steps, trials, ...).

    `trace(first_state, state) -> dict` picks what is recorded after every step (default: nothing beyond `alive` and `done`);
    `alive` (1 while the trial had not ended before the step) and `done` are always recorded.
    `randomization_fn` is Brax's `(model, rng) -> (model, in_axes)`, one model per trial (the same
    models for the same `rng` as Brax's domain-randomization wrapper gives).

    The steps run in jitted chunks of `chunk` steps; `until(arrays so far) -> bool` (optional) ends
    the rollout after the first chunk where it is true (every trial's outcome is known), so the
    arrays can be shorter than `num_steps`. Without `until`, or when it never holds, all `num_steps`
    are returned. `policy(obs, key) -> (action, extras)`; a `jax.tree_util.Partial` (as
    `vian_jax.learn.policy.make_jax_policy` gives) is an argument of the compiled program, not a constant,
    so the program is the same for every policy of the same network (JAX's persistent cache serves it).
    """
    from jax.tree_util import Partial

    from vian_jax.sim.envs.wrappers import RandomizedVmap, reset_keys

    k_rand, k_reset, k_act = jax.random.split(rng, 3)
    reset_k = jax.random.split(k_reset, num_trials)
    if randomization_fn is not None:
        venv = RandomizedVmap(env, randomization_fn)
        reset_k = reset_keys(reset_k, jax.random.split(k_rand, num_trials))
    else:
        venv = VmapWrapper(env)
    policy = policy if isinstance(policy, Partial) else Partial(policy)
    chunk = max(1, min(int(chunk), int(num_steps)))
    n_chunks = -(-int(num_steps) // chunk)
    keys = jax.random.split(k_act, num_steps)
    if n_chunks * chunk > num_steps:  # whole chunks; the steps past num_steps are dropped
        keys = jnp.concatenate([keys, jax.random.split(jax.random.fold_in(k_act, 1), n_chunks * chunk - num_steps)])
    keys = keys.reshape(n_chunks, chunk, *keys.shape[1:])

    @jax.jit
    def start(k):
        first = venv.reset(k)
        return first, (first, jnp.ones((num_trials,)))

    @jax.jit
    def run_chunk(policy, first, carry, ks):
        def step(carry, k):
            state, alive = carry
            action, _ = policy(state.obs, k)
            nxt = venv.step(state, action)
            out = {**trace(first, nxt), "alive": alive, "done": nxt.done}
            return (nxt, alive * (1.0 - nxt.done)), out

        return jax.lax.scan(step, carry, ks)

    first, carry = start(reset_k)
    parts: list[dict] = []
    for i in range(n_chunks):
        carry, traj = run_chunk(policy, first, carry, keys[i])
        parts.append({k: np.asarray(v) for k, v in jax.device_get(traj).items()})
        if until is not None and i + 1 < n_chunks:
            so_far = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
            if until(so_far):
                return so_far
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return {k: v[:num_steps] for k, v in out.items()}
