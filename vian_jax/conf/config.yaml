# Root config: `python -m vian_jax.train gait=horse` (groups: gait, task, scene, variant, preset).
defaults:
  - vian_schema
  - gait: horse
  - task: gait
  # the ground (flat, steps: env.scene); null: the task's own (its env config's default)
  - scene: null
  - variant: vian
  - preset: default
  - _self_
  - override hydra/job_logging: stdout
  # -m (multirun): each job its own training process, hydra.launcher.par at a time, then SWEEP_DIR/table.md
  - override hydra/launcher: vian_parallel

hydra:
  run:
    dir: ${vian_run_dir:${resume},${run_dir},${task},${clip},${variant}}
  sweep:
    dir: runs/multirun_${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.override_dirname}
  output_subdir: null
  job:
    chdir: false
