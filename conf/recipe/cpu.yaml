# Group `recipe`: how each model family is trained and sampled (conf/recipe/paper.yaml has the
# key names, conf/README.md the rule). The converged recipes of a 2-core CPU (experiment=cpu);
# the measurements behind each value are in docs/results.md ("Converged CPU recipes" and
# "Moved from config comments").
# grid_frac 0.5: half the flow refiner's training times at the one-step solver's query time t = 0.
refiner: {dropout: 0.0, grid_frac: 0.5}
gcn: {dropout: 0.1}
# TransFusion (the SwiftDiff teacher): x0-prediction, half the training times on the 20-step
# DDIM grid, no condition dropout (our sampler uses no guidance), no dropout; up to 120 epochs,
# stopped by predictor_plateau_stop. Each value's measurement is in docs/results.md.
transfusion:
  epochs: 120
  lr: 1.0e-3
  ddim_steps: 20
  prediction: x0
  grid_frac: 0.5
  p_uncond: 0.0
  dropout: 0.0
# 48 epochs, so the EMA weights (decay 0.995) forget their random initialisation.
humanmac: {epochs: 48, lr: 1.0e-3, ddim_steps: 20, prediction: x0}
# SwiftDiff distilled in one stage from a teacher-target bank of 16384 windows (the teacher's
# sampler runs once, not in every student step), up to 64 epochs with the plateau stop;
# data_lr: the student trained directly on data (predictor=swiftdiff_data).
swiftdiff:
  distill_epochs: 64
  data_epochs: 48
  one_step_epochs: 4
  lr: 3.0e-3
  data_lr: 1.0e-3
  two_stage: false
  target_bank: 16384
# VAE epochs are cheap; null windows: the run's samples_per_epoch (8192 at experiment=cpu).
dlow: {vae_epochs: 40, mapping_epochs: 1, vae_epoch_windows: null, mapping_epoch_windows: null}
