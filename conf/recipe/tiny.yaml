# Group `recipe`: how each model family is trained and sampled (conf/recipe/paper.yaml has the
# key names, conf/README.md the rule). One epoch of everything, for tests (seconds).
refiner: {dropout: 0.0, grid_frac: 0.0}
gcn: {dropout: 0.0}
transfusion:
  epochs: 1
  lr: 1.0e-3
  ddim_steps: 5
  prediction: eps
  grid_frac: 0.0
  p_uncond: 0.2
  dropout: 0.2
humanmac: {epochs: 1, lr: 1.0e-3, ddim_steps: 5, prediction: eps}
swiftdiff:
  distill_epochs: 1
  data_epochs: 1
  one_step_epochs: 1
  lr: 1.0e-3
  data_lr: ${.lr}
  two_stage: true
  target_bank: null
dlow: {vae_epochs: 1, mapping_epochs: 1, vae_epoch_windows: null, mapping_epoch_windows: null}
