# HumanMAC (Chen et al. 2023): transformer diffusion with AdaLN-style stylization, additive
# U-skips, 100-step DDIM with mask completion. Anchor (H36M): 8 layers, latent 512.
name: humanmac
ckpt: auto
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
  ddim_steps: ${size.humanmac.ddim_steps}
  p_uncond: 0.2
  # eps (the anchors) or v (velocity, Salimans & Ho 2022); see prediflow/models/predictors/diffusion.py
  prediction: ${size.humanmac.prediction}
train:
  mode: data
  max_epochs: ${size.humanmac.max_epochs}
  lr: ${size.humanmac.lr}
  warmup_frac: 0.01
  ema_decay: 0.995
