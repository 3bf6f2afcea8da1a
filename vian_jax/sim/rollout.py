"""Batched trials of a policy in an env: jitted scans over chunks of control steps, one model per trial.

Shared by the tasks' evaluation protocols (vian_jax.tasks); it knows nothing of any task: what is
recorded per step is the caller's `trace`.

`precompile(evaluation, ...)` compiles the programs of the rollout an evaluation would run, without
running it, and keeps them for the env: training calls it in a thread while the epochs run on the
device, so that its evaluation afterwards starts with compiled programs (no tracing, lowering or
compiling on the way to the evaluated policy).
"""

from __future__ import annotations

import threading
import weakref

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers.training import VmapWrapper


def _no_trace(first, nxt) -> dict:
    return {}


# Compiled (start, run_chunk) programs by env (held weakly: they go with it), then by what they were
# compiled for (`_program_key`); filled by `precompile`, used by `rollout`.
_PROGRAMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_COMPILE_ONLY = threading.local()  # precompile's mode, per thread: another thread's rollout runs as usual


class _Compiled(Exception):
    """Ends a precompiled evaluation at its rollout (precompile catches it)."""


def _program_key(num_trials: int, chunk: int, randomization_fn, trace, policy) -> tuple:
    """What a rollout's compiled programs depend on besides the env: the trial count, the chunk length,
    the functions they close over (by identity) and the policy's structure and parameter shapes."""
    leaves, treedef = jax.tree.flatten(policy)
    return (num_trials, chunk, randomization_fn, trace, treedef,
            tuple((np.shape(x), jax.dtypes.canonicalize_dtype(np.result_type(x))) for x in leaves))


def precompile(evaluation, env, *args, **kwargs) -> bool:
    """Runs `evaluation(env, *args, **kwargs)` (e.g. a task's `evaluate`) up to its first `rollout` call,
    compiles that rollout's programs instead of running it and keeps them for `env`: the same call
    later (the same env object, trial count, functions, and a policy of the same network, any
    parameters) runs them without compiling. True when a rollout was compiled, False when the
    evaluation ran to its end without one (it then ran in full)."""
    _COMPILE_ONLY.on = True
    try:
        evaluation(env, *args, **kwargs)
    except _Compiled:
        return True
    finally:
        _COMPILE_ONLY.on = False
    return False


def has_programs(env) -> bool:
    """True when `precompile` has compiled a rollout's programs for `env`."""
    return bool(_PROGRAMS.get(env))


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

    key = _program_key(num_trials, chunk, randomization_fn, trace, policy)
    compile_only = getattr(_COMPILE_ONLY, "on", False)
    compiled = _PROGRAMS.get(env, {}).get(key)
    if compiled is not None and not compile_only:
        start, run_chunk = compiled
    else:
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

    if compile_only:
        lowered = start.lower(reset_k)
        first_and_carry = jax.tree.map(lambda o: jax.ShapeDtypeStruct(o.shape, o.dtype), lowered.out_info)
        programs = (lowered.compile(), run_chunk.lower(policy, *first_and_carry, keys[0]).compile())
        _PROGRAMS.setdefault(env, {})[key] = programs
        raise _Compiled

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
