# @package _global_
# Finishes on 2 CPU cores in a few minutes: end-to-end check, not a useful policy. Its evaluation
# (4 trials of 2 s) cannot cover the task's 10 m, so success 0.00 is expected (the run says so).
ppo:
  num_timesteps: 2048
  num_envs: 16
  episode_length: 64
  unroll_length: 8
  batch_size: 16
  num_minibatches: 2
  num_updates_per_batch: 1
  policy_hidden: [32, 32]
  value_hidden: [32, 32]
  num_epochs: 2
  checkpoint_every: 1
eval:
  num_trials: 4
  time_limit: 2.0
video_seconds: 1.0
