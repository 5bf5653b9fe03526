# @package _global_
# The recipe that shows the method on a 2-core CPU: small models, fewer windows per epoch,
# evaluation on a fixed subset of test windows. Run with:
#   python train.py -m experiment=cpu refiner=flow,det,gcn robot_cond=true,false
defaults:
  - override /size: cpu
  - override /recipe: cpu
  - override /trainer: cpu

data:
  samples_per_epoch: 8192
  batch_size: 256
  eval_batch_size: 64
  max_eval_windows: 160
  # No augmentation: hrc_sim's scene is fixed in the robot-base frame, and rotated or mirrored
  # windows show layouts the test never does (measured: docs/results.md, "Moved from config comments").
  augment: {p_rotate: 0.0, p_mirror_x: 0.0, p_mirror_y: 0.0}

trainer:
  # The refiner's upper bound: plateau_stop ends it when its val curve is flat (why 120:
  # docs/results.md, "Moved from config comments").
  max_epochs: 120
  log_every_n_steps: 8
  # Validate every 2nd epoch (every epoch in a stage whose epochs 2 does not divide): a predictor
  # stage's validation runs its 20-step sampler and costs about as much as its training epoch.
  # Replayed on stop 19's curves, the main job's stages stop at the same steps; three of four
  # det/GCN runs would train longer (scripts/replay_plateau.py; docs/results.md, "Stop 20").
  check_val_every_n_epoch: 2

# Every stage stops when its val metric improved < 1 % over the last quarter of its training
# (never before a quarter of its planned steps) and keeps its best weights
# (prediflow/lit/plateau.py): the refiner on its median ADE, predictor stages on the ADE of
# their sample mean (the learnt mean motion #14 is about), not the energy score (why:
# docs/results.md, "Moved from config comments").
plateau_stop: {monitor: val/ade_median, window_frac: 0.25, tol: 0.01, min_frac: 0.25}
predictor_plateau_stop: {monitor: val/ade_mean, window_frac: 0.25, tol: 0.01, min_frac: 0.25}
# The distilled student on its val distillation loss: its sample mean reaches the teacher's within
# ~500 steps, while its loss and its spread go on improving (stopped on the mean, it kept step
# 256's weights: best-of-50 0.155 against 0.149 after 2048 steps; docs/results.md, "Stop 21").
distill_plateau_stop: {monitor: val/loss, window_frac: 0.25, tol: 0.01, min_frac: 0.25}

optim:
  # The refiner's: 2e-3 reached lr 1e-3's final val median by step 1792 and stopped lower, at
  # 3040 steps against 3072 (docs/results.md, "Stop 20").
  lr: 2.0e-3
  warmup_frac: 0.05
  ema_decay: 0.99

eval:
  n: 50
  m: 10
  val_n: 10
  val_m: 2
  # Samples per window of the predictor stages' validation (their learning curves).
  predictor_val_n: 8
  timing_runs: 20
