# DLow (Yuan & Kitani 2020): GRU CVAE, then the DLow mapping producing N diverse latent codes
# (docs/design.md §10). Built in stage "dlow" (what is served); training runs the stages in order.
name: dlow
ckpt: auto
# The predictor's own training seed. null: trained from the seed of the first run that needs it and
# cached for runs of every seed; an integer (e.g. seed=1 predictor.seed=1): trained from it and
# cached under it, so a second seed varies the predictor as well (prediflow.models.build.predictor_seed).
seed: null
net:
  # Motion relative to the last observed pose, in metres as in the anchor (docs/design.md §3,
  # §10): beta, lambda_v, d_scale and the recon/KL balance below are DLow's H36M values for
  # squared errors in m^2. A 10 cm unit (the diffusion models' 0.1) multiplies every squared
  # error by 100: KL then weighs 100x less against reconstruction, the prior samples decode
  # poorly and exp(-d^2 / d_scale) saturates (docs/results.md has the measured difference).
  data_scale: 1.0
  _target_: prediflow.models.predictors.dlow.DLow
  nk: 50
  nz: ${size.dlow.nz}
  rnn_dim: ${size.dlow.hidden}
  beta: 0.1
  lambda_v: 1000.0
  lambda_kl: 1.0
  lambda_j: 25.0
  d_scale: 100.0
  lambda_recon: 2.0
  stage: dlow
train:
  mode: data
  lr: 1.0e-3
  warmup_frac: 0.0
  ema_decay: null
  max_epochs: ${recipe.dlow.vae_epochs}
  # Stages run in this order, each overriding the keys above (anchor: VAE Adam 1e-3 at the
  # run's batch size; DLow mapping Adam 1e-4 at batch 32, so recipe=cpu's one epoch of 8192
  # windows is 256 steps). Epoch lengths come from the recipe (paper: the anchor's 5000 / 1000).
  stages:
    vae:
      max_epochs: ${recipe.dlow.vae_epochs}
      samples_per_epoch: ${recipe.dlow.vae_epoch_windows}
      lr: 1.0e-3
    dlow:
      max_epochs: ${recipe.dlow.mapping_epochs}
      samples_per_epoch: ${recipe.dlow.mapping_epoch_windows}
      lr: 1.0e-4
      batch_size: 32
