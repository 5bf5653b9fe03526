# Group `recipe`: how each model family is trained and sampled at an experiment's budget, read by
# conf/predictor/<family>.yaml and conf/refiner/<name>.yaml whatever role the family plays (a
# TransFusion is the same recipe as the predictor or as SwiftDiff's teacher). Sizes are in
# conf/size/, the run-level budget (windows per epoch, the refiner's epochs and lr, the
# evaluation protocol) in conf/experiment/. conf/README.md has the rule.
#
# Two counts are never called by one name here:
#   *_epochs         how many epochs a stage trains (an epoch = its samples_per_epoch random
#                    windows, data.samples_per_epoch unless the stage sets its own);
#   *_epoch_windows  how many windows one epoch of that stage draws (null: the run's
#                    data.samples_per_epoch).
#
# The paper's and the anchors' recipe (docs/design.md §12).
# refiner: the SE-Transformer refiners (flow, det, energy, meanflow); gcn: the GCN refiner.
refiner: {dropout: 0.2, grid_frac: 0.0}
gcn: {dropout: 0.5}
transfusion:
  epochs: 3000
  lr: 3.0e-4
  ddim_steps: 100
  prediction: eps
  grid_frac: 0.0
  p_uncond: 0.2
  dropout: 0.2
humanmac: {epochs: 1000, lr: 3.0e-4, ddim_steps: 100, prediction: eps}
swiftdiff:
  # distill_epochs: the student distilled from the teacher; data_epochs: the student trained
  # directly on data (predictor=swiftdiff_data); one_step_epochs: the one-step teacher of the
  # two-stage distillation.
  distill_epochs: 500
  data_epochs: 500
  one_step_epochs: 500
  lr: 3.0e-4
  data_lr: ${.lr}
  two_stage: true
  target_bank: null
# DLow: its VAE, then its mapping (the anchor's epochs of 5000 and 1000 windows).
dlow: {vae_epochs: 500, mapping_epochs: 500, vae_epoch_windows: 5000, mapping_epoch_windows: 1000}
