# @package _global_
# The recipe that shows the method on a 2-core CPU: small models, fewer windows per epoch,
# evaluation on a fixed subset of test windows. Run with:
#   python train.py -m experiment=cpu refiner=flow,det,gcn robot_cond=true,false
defaults:
  - override /size: cpu
  - override /trainer: cpu

data:
  samples_per_epoch: 8192
  batch_size: 256
  eval_batch_size: 64
  max_eval_windows: 160

trainer:
  max_epochs: 24
  log_every_n_steps: 8

optim:
  lr: 1.0e-3
  warmup_frac: 0.05
  ema_decay: 0.99

eval:
  n: 50
  m: 10
  val_n: 10
  val_m: 2
  timing_runs: 20
