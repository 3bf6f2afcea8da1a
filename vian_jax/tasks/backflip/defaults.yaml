# Hydra defaults of task=backflip, at the top level of the run config (vian_jax.tasks.register_defaults).
# Aperiodic task from the built-in backflip clip's key frames (vian_jax/tasks/backflip/env.py, docs/backflip.md).
task: backflip
clip: backflip
# the key frames are one pass, no cycles to play in time: the only index (its Task.reference_index)
reference:
  index: cycle
ppo:
  # the plan lasts about 1.1 s, success needs 1 s upright after landing: 3 s episodes (50 Hz)
  episode_length: 150
  num_timesteps: 50_000_000
  num_envs: 8192
  unroll_length: 20
  batch_size: 256
  num_minibatches: 32
  num_updates_per_batch: 4
  # a flip is about 1 s from take-off to a settled landing: horizon of ~50 steps
  discounting: 0.98
  # the zero action is already the flip plan: keep the exploration noise small
  entropy_cost: 0.003
  learning_rate: 3.0e-4
  # the setting its GPU runs were measured with (the gaits' adaptive_kl default is not yet measured here)
  learning_rate_schedule: constant
  # Brax's tanh-normal policy starts with action noise std ~0.69, which breaks the zero-action
  # flip plan in ~75 % of rollouts (docs/backflip.md); a learned-std normal policy starting at 0.3
  # keeps about half of the early rollouts flipping. Not yet checked by a GPU training run.
  policy_distribution: normal
  init_noise_std: 0.3
  num_epochs: 10
# the flip's target (the gaits': 0.95, EvalConfig.target)
eval:
  target: 0.9
# BackflipConfig overrides (vian_jax/tasks/backflip/env.py); the defaults are the tuned plan.
env: {}
