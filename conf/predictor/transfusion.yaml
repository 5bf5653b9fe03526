# TransFusion (Tian et al. 2024): SE-Transformer diffusion in DCT space, 100-step DDIM with mask
# completion. Anchor sizes for the 30 -> 120 frame (AMASS) setting: 13 layers, latent 512.
name: transfusion
ckpt: auto
net:
  # Motion relative to the last observed pose, in units of 10 cm (about unit variance).
  data_scale: 0.1
  _target_: prediflow.models.predictors.transfusion.TransFusion
  latent: ${size.transfusion.latent}
  depth: ${size.transfusion.depth}
  n_heads: 8
  ff_dim: ${size.transfusion.ff_dim}
  dropout: 0.2
  noise_steps: 1000
  ddim_steps: ${size.transfusion.ddim_steps}
  p_uncond: 0.2
  # eps (the anchors) or v (velocity, Salimans & Ho 2022); see prediflow/models/predictors/diffusion.py
  prediction: ${size.transfusion.prediction}
train:
  mode: data
  max_epochs: ${size.transfusion.max_epochs}
  lr: ${size.transfusion.lr}
  warmup_frac: 0.01
  ema_decay: 0.995
