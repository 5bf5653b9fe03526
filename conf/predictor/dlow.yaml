# DLow (Yuan & Kitani 2020): GRU CVAE, then the DLow mapping producing N diverse latent codes.
name: dlow
ckpt: auto
net:
  _target_: prediflow.models.predictors.dlow.DLow
  nz: 128
  nk: 50
train:
  mode: data
  max_epochs: 500
  lr: 1.0e-3
  warmup_frac: 0.0
  ema_decay: null
