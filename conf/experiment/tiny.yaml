# @package _global_
# Seconds-long smoke configuration (tests, CI): tiny data, tiny models, one epoch.
defaults:
  - override /data: hrc_sim_tiny
  - override /size: tiny
  - override /recipe: tiny
  - override /trainer: cpu
  - override /logger: csv
  - override /callbacks: none

data:
  samples_per_epoch: 64
  batch_size: 32
  eval_batch_size: 16
  max_eval_windows: 12

trainer:
  max_epochs: 1
  log_every_n_steps: 1
  # Quiet logs for tests and CI.
  enable_progress_bar: false

# Lightning refuses a progress-bar callback when enable_progress_bar is false, so drop the
# default callbacks' bar (build_callbacks skips null entries). With callbacks=none (the default
# above) this adds only a null entry; with callbacks=default it removes the progress bar
# (or heartbeat).
callbacks:
  progress: null

optim:
  alpha_batches: 1

eval:
  n: 4
  m: 2
  val_n: 2
  val_m: 2
  timing_warmup: 1
  timing_runs: 2
  shrink_grid: [0.0, 0.5, 1.0]
