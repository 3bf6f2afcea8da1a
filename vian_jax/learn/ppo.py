"""Brax PPO, run epoch by epoch.

The update is Brax's own (`brax.training.agents.ppo`: its networks, `compute_ppo_loss`, GAE,
running observation statistics, pmap over local devices with averaged gradients, exactly as
`ppo.train` composes them). `ppo.train` itself is a closed loop that checkpoints only the network
parameters; this module drives the same jitted training epoch from Python so that a run

* saves orbax checkpoints of the whole training state (optimizer state and step count included)
  and resumes from them,
* stops with a clear message, keeping the last good checkpoint, when parameters turn non-finite,
* follows the KL divergence with its learning rate (`learning_rate_schedule=adaptive_kl`, Brax's own
  rule `brax.training.agents.ppo.optimizer.adaptive_kl_learning_rate`, applied after every minibatch),
* keeps the best policy of the epochs a caller's `select` scores, beside the last (in the checkpoints too),
* reports compile time, steps/s, ETA, every episode metric (reward terms) and the update's KL,
  learning rate, clip fraction and entropy after each epoch,
* runs on every local GPU and, after `jax.distributed.initialize`, on several hosts.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax import envs
from brax.training import acting, gradients, types
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import optimizer as ppo_optimizer

from vian_jax._compat import device_put_replicated
from vian_jax.config import PPOConfig
from vian_jax.learn.checkpoints import (  # noqa: F401  (also offered here, where they were defined before)
    CheckpointDamaged, CheckpointError, Checkpointer, _quiet_abandoned_orbax_reads, _why_unreadable)
from vian_jax.sim.envs.wrappers import reset_keys, wrap_for_training

AXIS = "devices"


class TrainingDivergedError(RuntimeError):
    """Raised when the parameters become non-finite; the last good checkpoint is kept."""


@flax.struct.dataclass
class TrainingState:
    optimizer_state: Any
    params: ppo_losses.PPONetworkParams
    normalizer_params: running_statistics.RunningStatisticsState


@dataclass(frozen=True)
class BatchLayout:
    """How the batch is split over processes and devices (checked arithmetic, see `layout`)."""

    num_envs: int
    device_count: int
    local_device_count: int
    envs_per_device: int
    unrolls_per_step: int
    env_steps_per_training_step: int
    training_steps_per_epoch: int
    num_epochs: int

    @property
    def env_steps_per_epoch(self) -> int:
        return self.env_steps_per_training_step * self.training_steps_per_epoch

    @property
    def total_env_steps(self) -> int:
        return self.env_steps_per_epoch * self.num_epochs


def layout(cfg: PPOConfig, local_device_count: int, process_count: int = 1) -> BatchLayout:
    """Splits `cfg`'s batch over devices the way Brax's `ppo.train` does, with clear errors.

    Every device steps `num_envs / device_count` environments; one training step collects
    `batch_size * num_minibatches` rollouts of `unroll_length` steps over all devices.
    """
    device_count = local_device_count * process_count
    if cfg.num_envs % device_count:
        raise ValueError(f"ppo.num_envs={cfg.num_envs} must be a multiple of the device count {device_count}")
    rollouts = cfg.batch_size * cfg.num_minibatches
    if rollouts % cfg.num_envs:
        raise ValueError(
            f"ppo.batch_size*ppo.num_minibatches={rollouts} must be a multiple of ppo.num_envs={cfg.num_envs}"
        )
    if cfg.batch_size % device_count:
        raise ValueError(f"ppo.batch_size={cfg.batch_size} must be a multiple of the device count {device_count}")
    per_step = rollouts * cfg.unroll_length
    total_steps = math.ceil(cfg.num_timesteps / per_step)
    per_epoch = max(1, math.ceil(total_steps / cfg.num_epochs))
    num_epochs = math.ceil(total_steps / per_epoch)  # no epoch past the steps asked for (<= cfg.num_epochs)
    return BatchLayout(
        num_envs=cfg.num_envs,
        device_count=device_count,
        local_device_count=local_device_count,
        envs_per_device=cfg.num_envs // device_count,
        unrolls_per_step=rollouts // cfg.num_envs,
        env_steps_per_training_step=per_step,
        training_steps_per_epoch=per_epoch,
        num_epochs=num_epochs,
    )


def make_networks(obs_size, action_size: int, cfg: PPOConfig) -> ppo_networks.PPONetworks:
    """Brax PPO networks; dict observations use `state` for the policy, `privileged_state` for the critic."""
    normalize = running_statistics.normalize if cfg.normalize_observations else types.identity_observation_preprocessor
    keys = {}
    if isinstance(obs_size, dict):
        keys = {"policy_obs_key": "state", "value_obs_key": "privileged_state" if "privileged_state" in obs_size else "state"}
    return ppo_networks.make_ppo_networks(
        obs_size,
        action_size,
        preprocess_observations_fn=normalize,
        policy_hidden_layer_sizes=tuple(cfg.policy_hidden),
        value_hidden_layer_sizes=tuple(cfg.value_hidden),
        distribution_type=cfg.policy_distribution,
        init_noise_std=cfg.init_noise_std,
        **keys,
    )


def _unreplicate(tree):
    return jax.tree.map(lambda x: x.addressable_shards[0].data.squeeze(0), tree)


def _all_finite(tree) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(x)))) for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating))


@dataclass
class EpochReport:
    epoch: int
    env_steps: int
    total_env_steps: int
    seconds: float
    steps_per_second: float
    eta_seconds: float
    metrics: dict[str, float]
    checkpointed: bool = False
    """Whether this epoch's checkpoint was written (every `PPOConfig.checkpoint_every` epochs and the last)."""


@dataclass
class TrainResult:
    make_policy: Callable
    params: tuple
    """(normalizer, policy, value) parameters of the policy kept: the best one `select` scored (the
    last epoch's where it scored none)."""
    networks: ppo_networks.PPONetworks
    env_steps: int
    history: list[EpochReport]
    timings: dict[str, float] = field(default_factory=dict)
    """Wall seconds of `train`'s steps: setup (env reset, randomized models, networks; compiles the
    reset), restore, compile (the training epoch), epochs (sum), select (the caller's scoring),
    checkpoints (the saves), total."""
    last_params: tuple | None = None
    """The last epoch's parameters."""
    best: dict = field(default_factory=dict)
    """The kept policy's epoch, env_steps and score (score None: `select` scored no epoch, the last is kept)."""


def _best_record(params: tuple, score: float = -math.inf, epoch: int = 0, env_steps: int = 0) -> dict:
    """The best policy so far as the checkpoints hold it (score -inf: none scored yet)."""
    return {"params": params, "score": np.float64(score), "epoch": np.int64(epoch), "env_steps": np.int64(env_steps)}


def checkpoint_payload(ts: TrainingState, key, env_steps: int, epoch: int, best: dict) -> dict:
    """What a checkpoint holds: the training state, the key, the step and epoch counts and the best policy
    so far (`_best_record`); with any values of the right structure, the template a restore reads into."""
    return {"state": ts, "key": key, "env_steps": np.int64(env_steps), "epoch": np.int64(epoch), "best": best}


def restore_template(ts: TrainingState, key) -> dict:
    """A checkpoint's structure for `Checkpointer.restore`, from any training state of the run's network."""
    return checkpoint_payload(ts, key, 0, 0, _best_record(_params(ts)))


def _params(ts: TrainingState) -> tuple:
    return (ts.normalizer_params, ts.params.policy, ts.params.value)


def _split_keys(seed: int):
    """(local key, env key, policy key, value key) of a run, as Brax's `ppo.train` splits them."""
    key = jax.random.PRNGKey(seed)
    global_key, local_key = jax.random.split(key)
    local_key = jax.random.fold_in(local_key, jax.process_index())
    local_key, key_env = jax.random.split(local_key)
    key_policy, key_value = jax.random.split(global_key)
    return local_key, key_env, key_policy, key_value


def _wrap_env(env: envs.Env, cfg: PPOConfig, lay: BatchLayout, key_env, randomization_fn: Callable | None):
    """Brax's training wrappers (episode length, auto-reset, one randomized model per env, made in the
    traced reset: `envs.wrappers.RandomizedVmap`) and the first env state, `lay.envs_per_device` envs
    on each local device."""
    wrapped = wrap_for_training(env, cfg.episode_length, randomization_fn)
    key_envs = jax.random.split(key_env, lay.envs_per_device * lay.local_device_count)
    key_envs = jnp.reshape(key_envs, (lay.local_device_count, lay.envs_per_device, -1))
    if randomization_fn is not None:  # env i's model on every device from the same key, as Brax's ppo.train
        model_keys = jax.random.split(key_env, lay.envs_per_device)
        key_envs = jax.vmap(lambda k: reset_keys(k, model_keys))(key_envs)
    env_state = jax.pmap(wrapped.reset, axis_name=AXIS)(key_envs)
    return wrapped, env_state


def _obs_size(env_state):
    obs_size = jax.tree.map(lambda x: x.shape[2:], env_state.obs)
    if isinstance(obs_size, tuple) and len(obs_size) == 1:
        obs_size = obs_size[0]
    return obs_size


def _adaptive_kl(cfg: PPOConfig) -> bool:
    return cfg.learning_rate_schedule == "adaptive_kl"


def _optimizer(cfg: PPOConfig):
    """Adam after a global-norm clip; with the adaptive_kl schedule its rate is a hyperparameter in the
    optimizer state (optax.inject_hyperparams, as Brax's `ppo.train` makes it), so checkpoints keep it."""
    adam = optax.inject_hyperparams(optax.adam)(learning_rate=cfg.learning_rate) if _adaptive_kl(cfg) else optax.adam(cfg.learning_rate)
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), adam)


def _loss_with_diagnostics(params, normalizer_params, data, rng, *, network, cfg: PPOConfig):
    """Brax's `compute_ppo_loss`, and beside its metrics the fraction of the minibatch's samples whose
    probability ratio PPO clips (`clip_fraction`) and the policy's entropy (`entropy`, the term the
    entropy cost weights)."""
    loss, metrics = ppo_losses.compute_ppo_loss(
        params, normalizer_params, data, rng, ppo_network=network, entropy_cost=cfg.entropy_cost,
        discounting=cfg.discounting, reward_scaling=cfg.reward_scaling, gae_lambda=cfg.gae_lambda,
        clipping_epsilon=cfg.clipping_epsilon, normalize_advantage=True,
    )
    dist = network.parametric_action_distribution
    logits = jax.lax.stop_gradient(network.policy_network.apply(normalizer_params, params.policy, data.observation))
    extras = data.extras["policy_extras"]
    ratio = jnp.exp(dist.log_prob(logits, extras["raw_action"]) - extras["log_prob"])
    metrics["clip_fraction"] = jnp.mean((jnp.abs(ratio - 1.0) > cfg.clipping_epsilon).astype(jnp.float32))
    metrics["entropy"] = jnp.mean(dist.entropy(logits, rng))
    return loss, metrics


def _initial_state(network, obs_size, cfg: PPOConfig, key_policy, key_value) -> TrainingState:
    """Fresh network parameters, Adam state and observation statistics."""
    init_params = ppo_losses.PPONetworkParams(
        policy=network.policy_network.init(key_policy), value=network.value_network.init(key_value)
    )
    obs_spec = jax.tree.map(lambda s: specs.Array(s, jnp.dtype("float32")), obs_size, is_leaf=lambda x: isinstance(x, tuple))
    return TrainingState(
        optimizer_state=_optimizer(cfg).init(init_params),
        params=init_params,
        normalizer_params=running_statistics.init_state(obs_spec),
    )


def _make_training_epoch(wrapped, network, cfg: PPOConfig, lay: BatchLayout):
    """The pmapped training epoch `(state, env_state, keys) -> (state, env_state, loss metrics, episode sums)`:
    `lay.training_steps_per_epoch` training steps, each `lay.unrolls_per_step` unrolls of
    `cfg.unroll_length` steps, then `cfg.num_updates_per_batch` passes of `cfg.num_minibatches` Adam steps
    on Brax's PPO loss."""
    make_policy = ppo_networks.make_inference_fn(network)
    optimizer = _optimizer(cfg)
    adaptive = _adaptive_kl(cfg)
    loss_fn = functools.partial(_loss_with_diagnostics, network=network, cfg=cfg)
    loss_and_pgrad = gradients.loss_and_pgrad(loss_fn, pmap_axis_name=AXIS, has_aux=True)

    def minibatch_step(carry, data, normalizer_params):
        opt_state, params, k = carry
        k, k_loss = jax.random.split(k)
        (_, metrics), grads = loss_and_pgrad(params, normalizer_params, data, k_loss)
        if adaptive:  # Brax's rule, on the KL averaged over devices (every device then has the same rate)
            opt_state, lr = ppo_optimizer.adaptive_kl_learning_rate(
                opt_state, jax.lax.pmean(metrics["kl_mean"], AXIS), cfg.desired_kl,
                min_learning_rate=cfg.min_learning_rate, max_learning_rate=cfg.max_learning_rate)
        else:
            lr = jnp.asarray(cfg.learning_rate, jnp.float32)
        metrics["learning_rate"] = lr
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (opt_state, optax.apply_updates(params, updates), k), metrics

    def sgd_step(carry, _, data, normalizer_params):
        opt_state, params, k = carry
        k, k_perm, k_grad = jax.random.split(k, 3)

        def shuffle(x):
            x = jax.random.permutation(k_perm, x)
            return jnp.reshape(x, (cfg.num_minibatches, -1) + x.shape[1:])

        (opt_state, params, _), metrics = jax.lax.scan(
            functools.partial(minibatch_step, normalizer_params=normalizer_params),
            (opt_state, params, k_grad),
            jax.tree.map(shuffle, data),
            length=cfg.num_minibatches,
        )
        return (opt_state, params, k), metrics

    def training_step(carry, _):
        ts, state, k = carry
        k_sgd, k_unroll, k_next = jax.random.split(k, 3)
        policy = make_policy((ts.normalizer_params, ts.params.policy, ts.params.value))

        def unroll(c, _):
            s, kk = c
            kk, k_next_unroll = jax.random.split(kk)
            s, data = acting.generate_unroll(
                wrapped, s, policy, kk, cfg.unroll_length, extra_fields=("truncation", "episode_metrics", "episode_done")
            )
            return (s, k_next_unroll), data

        (state, _), data = jax.lax.scan(unroll, (state, k_unroll), (), length=lay.unrolls_per_step)
        data = jax.tree.map(lambda x: jnp.swapaxes(x, 1, 2), data)
        data = jax.tree.map(lambda x: jnp.reshape(x, (-1,) + x.shape[2:]), data)

        extras = data.extras["state_extras"]
        done = extras["episode_done"]
        episode = {k2: jnp.sum(v * done) for k2, v in extras["episode_metrics"].items()}
        episode["count"] = jnp.sum(done)
        # every transition of the batch, not only the episodes that ended in it (see "reward per step" in docs/training.md)
        episode["_reward_sum"] = jnp.sum(data.reward)

        # The observation statistics take the batch before the updates (Brax's order for a constant rate) or,
        # for the adaptive rate, after them (Brax's order there: the KL then compares the new policy with the
        # one that collected the batch under the statistics it acted with).
        normalizer_params = ts.normalizer_params
        if not adaptive:
            normalizer_params = running_statistics.update(normalizer_params, data.observation, pmap_axis_name=AXIS)
        (opt_state, params, _), loss_metrics = jax.lax.scan(
            functools.partial(sgd_step, data=data, normalizer_params=normalizer_params),
            (ts.optimizer_state, ts.params, k_sgd),
            (),
            length=cfg.num_updates_per_batch,
        )
        if adaptive:
            normalizer_params = running_statistics.update(normalizer_params, data.observation, pmap_axis_name=AXIS)
        ts = TrainingState(optimizer_state=opt_state, params=params, normalizer_params=normalizer_params)
        kl_max = jnp.max(loss_metrics["kl_mean"])
        loss_metrics = jax.tree.map(jnp.mean, loss_metrics)
        loss_metrics["kl_max"] = kl_max  # the largest minibatch KL of the step: a spike shows here first
        return (ts, state, k_next), (loss_metrics, episode)

    def training_epoch(ts, state, k):
        (ts, state, _), (loss_metrics, episode) = jax.lax.scan(
            training_step, (ts, state, k), (), length=lay.training_steps_per_epoch
        )
        loss_metrics = {name: (jnp.max(v) if name == "kl_max" else jnp.mean(v)) for name, v in loss_metrics.items()}
        episode = jax.lax.psum(jax.tree.map(jnp.sum, episode), AXIS)
        return ts, state, loss_metrics, episode

    return jax.pmap(training_epoch, axis_name=AXIS, donate_argnums=(0, 1))


@dataclass(frozen=True)
class TerrainCurriculum:
    """`train`'s `curriculum` for envs with randomized box steps (`RandomizedVmap` under the training
    wrappers): before each epoch every step's height is `scale(progress)` of the height its model
    sampled, growing linearly from `start` to 1 over the first `until` of the training (`progress`:
    the share of the epochs done)."""

    step_ids: tuple[int, ...]
    start: float
    until: float

    def scale(self, progress: float) -> float:
        return self.start + (1.0 - self.start) * min(1.0, progress / self.until)

    def apply(self, wrapped, env_state, ratio):
        """`env_state` (one device's envs) with every step's height multiplied by `ratio`."""
        from vian_jax.sim.randomize import scale_step_heights

        vmapped = wrapped
        while not hasattr(vmapped, "randomized_fields"):
            vmapped = vmapped.env
        fields = scale_step_heights(vmapped.randomized_fields(env_state), self.step_ids, ratio)
        return vmapped.with_randomized_fields(env_state, fields)


def _restore(checkpointer: Checkpointer | None, ts: TrainingState, local_key, best: dict):
    """(state, key, env steps, epoch, best) from the newest checkpoint that verifies (its checksums,
    then finite values) and restores, or the fresh ones."""
    if checkpointer is None:
        raise ValueError("resume requested without a checkpoint_dir (or on a process other than 0)")
    latest = checkpointer.restore_latest(restore_template(ts, local_key))
    if latest is None:
        print(f"[vian_jax] no checkpoint in {checkpointer.directory} yet: training from the start", flush=True)
        return ts, local_key, 0, 0, best
    step, restored = latest
    print(f"[vian_jax] resuming from checkpoint {checkpointer.step_directory(step)} (epoch {int(restored['epoch'])},"
          f" env step {int(restored['env_steps'])})", flush=True)
    return restored["state"], restored["key"], int(restored["env_steps"]), int(restored["epoch"]), restored["best"]


def _check_finite(host_ts: TrainingState, checkpointer: Checkpointer | None, epoch: int, env_steps: int,
                  lay: BatchLayout) -> None:
    """TrainingDivergedError when the epoch's parameters or statistics are not all finite. The
    message names the newest checkpoint whose files still match their checksums, and what to do
    (advice that `resume=` accepts: it continues with the run's settings and cannot change
    ppo.learning_rate)."""
    if _all_finite((host_ts.params, host_ts.normalizer_params)):
        return
    if checkpointer is not None:
        checkpointer.wait_until_finished()
    good = checkpointer.newest_verified_step() if checkpointer else None
    if good is not None:
        where = (f"the last good checkpoint (its checksums verify) is {checkpointer.step_directory(good)} (env step {good}):"
                 f" resume={checkpointer.directory.parent} continues from it with the run's settings")
    else:
        where = "no checkpoint had been written yet"
    raise TrainingDivergedError(
        f"training produced non-finite parameters in epoch {epoch + 1} (env steps {env_steps}-"
        f"{env_steps + lay.env_steps_per_epoch}); stopped without saving them; {where}. "
        "To train with a lower ppo.learning_rate start a new run (resume= cannot change it); check the environment's"
        " rewards for NaN."
    )


def _epoch_metrics(loss_metrics: dict, episode: dict, lay: BatchLayout) -> dict[str, float]:
    """An epoch's logged metrics: mean losses, episodes ended, reward per step, per-episode means."""
    metrics = {f"loss/{k}": float(v) for k, v in loss_metrics.items()}
    episode = dict(episode)
    count = float(episode.pop("count"))
    metrics["episode/count"] = count
    metrics["rollout/reward_per_step"] = float(episode.pop("_reward_sum")) / lay.env_steps_per_epoch
    if count > 0:
        length = float(episode["length"])
        for k, v in episode.items():
            name = "episode/sum_reward" if k == "sum_reward" else f"episode/{k}"
            metrics[name] = float(v) / count if k in ("sum_reward", "length") else float(v) / max(length, 1.0)
    return metrics


def train(
    env: envs.Env,
    cfg: PPOConfig,
    *,
    seed: int = 0,
    randomization_fn: Callable | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    on_epoch: Callable[[EpochReport], None] | None = None,
    on_compile: Callable[[float], None] | None = None,
    select: Callable[[EpochReport, tuple], float | None] | None = None,
    curriculum: TerrainCurriculum | None = None,
) -> TrainResult:
    """Trains `env` with Brax PPO. `randomization_fn(model, rng) -> (model, in_axes)` is Brax's form.

    Steps: split the seed's keys; wrap the env and reset it on every local device; make the networks
    and their fresh state (or restore the newest checkpoint); compile the training epoch ahead of
    time; run the epochs, each checked for non-finite parameters, scored, checkpointed (every
    `cfg.checkpoint_every` epochs and the last) and reported.

    `select(report, params) -> score or None` scores an epoch's (normalizer, policy, value) parameters
    (None: not this epoch); the best score so far, ties to the later epoch, is the policy
    `TrainResult.params` returns (the last epoch's where none was scored); checkpoints hold it, so a
    resumed run keeps it. A score is added to the report's metrics as `select/score`, before
    `on_epoch`, with `select/best_epoch`, the epoch of the policy kept so far. `curriculum` (a `TerrainCurriculum`) sets the training envs' step heights before each
    epoch (the report's `curriculum/terrain_scale`); a resumed run's envs, reset at their full heights,
    are set to the scale of the epoch it resumes at. `on_epoch` may raise KeyboardInterrupt to stop: the epoch's checkpoint is then
    written first, where it was not. `TrainResult.timings` says where the time went.
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    local_devices = jax.local_devices()
    lay = layout(cfg, len(local_devices), jax.process_count())
    local_key, key_env, key_policy, key_value = _split_keys(seed)

    wrapped, env_state = _wrap_env(env, cfg, lay, key_env, randomization_fn)
    network = make_networks(_obs_size(env_state), env.action_size, cfg)
    ts = _initial_state(network, _obs_size(env_state), cfg, key_policy, key_value)
    jax.block_until_ready(env_state)
    timings["setup_s"] = time.perf_counter() - t_start

    checkpointer = Checkpointer(checkpoint_dir) if checkpoint_dir is not None and jax.process_index() == 0 else None
    env_steps, start_epoch = 0, 0
    best = _best_record(_params(ts))
    if resume:
        t0 = time.perf_counter()
        ts, local_key, env_steps, start_epoch, best = _restore(checkpointer, ts, local_key, best)
        timings["restore_s"] = time.perf_counter() - t0

    ts = device_put_replicated(ts, local_devices)
    training_epoch = _make_training_epoch(wrapped, network, cfg, lay)
    terrain_scale = 1.0  # the envs' step heights, as a share of the sampled ones
    if curriculum is not None:
        rescale = jax.pmap(functools.partial(curriculum.apply, wrapped), axis_name=AXIS)

        def set_terrain(env_state, epoch: int):
            nonlocal terrain_scale
            target = curriculum.scale(epoch / lay.num_epochs)
            if target != terrain_scale:
                env_state = rescale(env_state, jnp.full((lay.local_device_count,), target / terrain_scale, jnp.float32))
                terrain_scale = target
            return env_state

        env_state = set_terrain(env_state, start_epoch)
    if jax.process_count() == 1:
        # Compile ahead of time so that the first epoch's steps/s is a true rate. (Across
        # processes an AOT-compiled pmap expects global shapes, so there it compiles on first call.)
        t0 = time.perf_counter()
        epoch_keys = jax.random.split(local_key, lay.local_device_count)
        training_epoch = training_epoch.lower(ts, env_state, epoch_keys).compile()
        timings["compile_s"] = time.perf_counter() - t0
        if on_compile is not None:
            on_compile(timings["compile_s"])
    history: list[EpochReport] = []
    train_seconds = checkpoint_seconds = select_seconds = 0.0

    def save(report: EpochReport, host_ts: TrainingState) -> None:
        nonlocal checkpoint_seconds
        if checkpointer is None or report.checkpointed:
            return
        t0 = time.perf_counter()
        checkpointer.save(report.env_steps, checkpoint_payload(host_ts, local_key, report.env_steps, report.epoch, best))
        checkpoint_seconds += time.perf_counter() - t0
        report.checkpointed = True

    try:
        for epoch in range(start_epoch, lay.num_epochs):
            if curriculum is not None:
                env_state = set_terrain(env_state, epoch)
            local_key, epoch_key = jax.random.split(local_key)
            t0 = time.perf_counter()
            ts, env_state, loss_metrics, episode = training_epoch(
                ts, env_state, jax.random.split(epoch_key, lay.local_device_count)
            )
            loss_metrics, episode = jax.device_get(_unreplicate((loss_metrics, episode)))
            seconds = time.perf_counter() - t0
            host_ts = _unreplicate(ts)
            _check_finite(host_ts, checkpointer, epoch, env_steps, lay)
            env_steps += lay.env_steps_per_epoch
            train_seconds += seconds
            sps = lay.env_steps_per_epoch / seconds
            rate = (len(history) + 1) * lay.env_steps_per_epoch / train_seconds
            eta = (lay.num_epochs - epoch - 1) * lay.env_steps_per_epoch / rate
            report = EpochReport(epoch + 1, env_steps, lay.total_env_steps, seconds, sps, eta,
                                 _epoch_metrics(loss_metrics, episode, lay))
            if curriculum is not None:
                report.metrics["curriculum/terrain_scale"] = terrain_scale
            history.append(report)
            if select is not None:
                t0 = time.perf_counter()
                score = select(report, _params(host_ts))
                select_seconds += time.perf_counter() - t0
                if score is not None:
                    report.metrics["select/score"] = float(score)
                    if score >= float(best["score"]):  # (on the host: the device's buffers are donated to the next epoch)
                        best = _best_record(jax.device_get(_params(host_ts)), score, report.epoch, env_steps)
                    report.metrics["select/best_epoch"] = int(best["epoch"])
            if (epoch + 1) % cfg.checkpoint_every == 0 or epoch + 1 == lay.num_epochs:
                save(report, host_ts)
            if on_epoch is not None:
                try:
                    on_epoch(report)
                except KeyboardInterrupt:
                    save(report, host_ts)  # a stop after epoch N resumes from epoch N
                    raise
    finally:
        if checkpointer is not None:  # the last save (also after Ctrl-C in on_epoch) is complete on disk
            t0 = time.perf_counter()
            checkpointer.wait_until_finished()
            checkpoint_seconds += time.perf_counter() - t0
    timings["epochs_s"] = train_seconds
    if select is not None:
        timings["select_s"] = select_seconds
    timings["checkpoints_s"] = checkpoint_seconds
    timings["total_s"] = time.perf_counter() - t_start

    last = _params(_unreplicate(ts))
    scored = math.isfinite(float(best["score"]))
    kept = {"epoch": int(best["epoch"]), "env_steps": int(best["env_steps"]), "score": float(best["score"])} if scored \
        else {"epoch": lay.num_epochs, "env_steps": env_steps, "score": None}
    return TrainResult(ppo_networks.make_inference_fn(network), best["params"] if scored else last, network, env_steps,
                       history, timings, last_params=last, best=kept)
