"""Batched trials of a policy in an env: one jitted scan over control steps, one model per trial.

Shared by the tasks' evaluation protocols (vian_jax.tasks); it knows nothing of any task: what is
recorded per step is the caller's `trace`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np


def _no_trace(first, nxt) -> dict:
    return {}


def rollout(env, policy, rng, num_trials: int, num_steps: int, randomization_fn=None, trace=_no_trace) -> dict:
    """Runs `num_trials` trials for `num_steps` control steps; returns per-step arrays (steps, trials, ...).

    `trace(first_state, state) -> dict` picks what is recorded after every step (default: nothing beyond `alive` and `done`);
    `alive` (1 while the trial had not ended before the step) and `done` are always recorded.
    `randomization_fn` is Brax's `(model, rng) -> (model, in_axes)`, one model per trial.
    """
    from brax.envs.wrappers.training import DomainRandomizationVmapWrapper, VmapWrapper

    k_rand, k_reset, k_act = jax.random.split(rng, 3)
    if randomization_fn is not None:
        venv = DomainRandomizationVmapWrapper(env, functools.partial(randomization_fn, rng=jax.random.split(k_rand, num_trials)))
    else:
        venv = VmapWrapper(env)

    @jax.jit
    def run(k_reset, k_act):
        first = venv.reset(jax.random.split(k_reset, num_trials))

        def step(carry, k):
            state, alive = carry
            action, _ = policy(state.obs, k)
            nxt = venv.step(state, action)
            out = {**trace(first, nxt), "alive": alive, "done": nxt.done}
            return (nxt, alive * (1.0 - nxt.done)), out

        _, traj = jax.lax.scan(step, (first, jnp.ones((num_trials,))), jax.random.split(k_act, num_steps))
        return traj

    return {k: np.asarray(v) for k, v in jax.device_get(run(k_reset, k_act)).items()}


