# SwiftDiff (Tian et al.): one-step spatial-temporal MLP distilled from TransFusion in two stages
# (multi-step teacher -> one-step teacher of the same architecture -> MLP student). The paper's
# "balance" model for the 60 Hz setting: 10 mixer blocks, latent 896, t* = 981 (DDIM 50).
defaults:
  - transfusion@teacher
  - _self_

name: swiftdiff
ckpt: auto
net:
  # Motion relative to the last observed pose, in units of 10 cm (about unit variance).
  data_scale: 0.1
  _target_: prediflow.models.predictors.swiftdiff.SwiftDiff
  latent: ${size.swiftdiff.latent}
  depth: ${size.swiftdiff.depth}
  dropout: 0.2
  noise_steps: 1000
  ddim_steps: 50
  loss_mode: x0
train:
  # distill (the SwiftDiff way) or data (train the student directly, for comparison).
  mode: distill
  max_epochs: ${size.swiftdiff.max_epochs}
  lr: ${size.swiftdiff.lr}
  warmup_frac: 0.01
  ema_decay: 0.995
  one_step:
    max_epochs: ${size.swiftdiff.one_step_epochs}
    lr: 1.0e-4
    warmup_frac: 0.01
    ema_decay: 0.995
