# HumanMAC (Chen et al. 2023): transformer diffusion with AdaLN-style stylization, additive
# U-skips, 100-step DDIM with mask completion. Anchor (H36M): 8 layers, latent 512.
name: humanmac
ckpt: auto
# The predictor's own training seed. null: trained from the seed of the first run that needs it and
# cached for runs of every seed; an integer (e.g. seed=1 predictor.seed=1): trained from it and
# cached under it, so a second seed varies the predictor as well (prediflow.models.build.predictor_seed).
seed: null
net:
  # Motion relative to the last observed pose, in units of 10 cm (about unit variance).
  data_scale: 0.1
  _target_: prediflow.models.predictors.humanmac.HumanMAC
  latent: ${size.humanmac.latent}
  depth: ${size.humanmac.depth}
  n_heads: 8
  ff_dim: ${size.humanmac.ff_dim}
  dropout: 0.2
  noise_steps: 1000
  ddim_steps: ${recipe.humanmac.ddim_steps}
  # Condition dropout in training (the anchors' classifier-free training; our sampler uses no
  # guidance, so 0 spends every step on the conditional model).
  p_uncond: 0.2
  # eps (the anchors) or v (velocity, Salimans & Ho 2022); see prediflow/models/predictors/diffusion.py
  prediction: ${recipe.humanmac.prediction}
  # Share of training timesteps on the sampler's DDIM grid (0: uniform, the anchors).
  grid_frac: 0.0
train:
  mode: data
  max_epochs: ${recipe.humanmac.epochs}
  lr: ${recipe.humanmac.lr}
  warmup_frac: 0.01
  ema_decay: 0.995
  # Validation sample metrics (val/ade_best, val/ade_median, val/ade_mean of the saved EMA
  # weights with this many samples per window; 0: only val/loss) and the plateau stop
  # (prediflow/lit/plateau.py; null: train all max_epochs). Both from the run's config.
  val_n: ${oc.select:eval.predictor_val_n,0}
  plateau: ${oc.select:predictor_plateau_stop,null}
