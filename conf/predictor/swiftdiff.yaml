# SwiftDiff (Tian et al.): one-step spatial-temporal MLP distilled from TransFusion in two stages
# (multi-step teacher -> one-step teacher of the same architecture -> MLP student). The paper's
# "balance" model for the 60 Hz setting: 10 mixer blocks, latent 896, t* = 981 (DDIM 50).
defaults:
  - transfusion@teacher
  - _self_

name: swiftdiff
ckpt: auto
# The predictor's own training seed. null: trained from the seed of the first run that needs it and
# cached for runs of every seed; an integer (e.g. seed=1 predictor.seed=1): trained from it and
# cached under it, so a second seed varies the predictor as well (prediflow.models.build.predictor_seed).
seed: null
# The teacher is trained from the same seed.
teacher:
  seed: ${..seed}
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
  # eps = x_T - f(x_T, c): an untrained student predicts x0 ~ 0, not 35.7 x the noise
  # (prediflow's choice; the public SwiftDiff MLP outputs eps directly).
  eps_skip: true
train:
  # distill (the SwiftDiff way) or data (train the student directly, for comparison).
  mode: distill
  # Two stages (multi-step teacher -> one-step teacher -> student) as SwiftDiff, or one
  # (the student matches the multi-step teacher's DDIM sample from the same noise).
  two_stage: ${recipe.swiftdiff.two_stage}
  max_epochs: ${recipe.swiftdiff.distill_epochs}
  lr: ${recipe.swiftdiff.lr}
  warmup_frac: 0.01
  ema_decay: 0.995
  # Teacher-target bank (windows): run the teacher once on this many augmented training windows
  # and train the student on those (condition, noise, target) triples, instead of running the
  # teacher's sampler inside every student step (Luhman & Luhman 2021). null: off.
  target_bank: ${recipe.swiftdiff.target_bank}
  # Validation sample metrics (val/ade_best, val/ade_median, val/ade_mean of the saved EMA
  # weights with this many samples per window; 0: only val/loss) and the plateau stop
  # (prediflow/lit/plateau.py; null: train all max_epochs; a distilled student's own one, on
  # its distillation loss). Both from the run's config.
  val_n: ${oc.select:eval.predictor_val_n,0}
  plateau: ${oc.select:distill_plateau_stop,null}
  one_step:
    max_epochs: ${recipe.swiftdiff.one_step_epochs}
    lr: 1.0e-4
    warmup_frac: 0.01
    ema_decay: 0.995
    target_bank: null
