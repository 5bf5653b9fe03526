task_name: train
seed: 0
threads: null
robot_cond: true
agg: mean
ckpt_path: null
resume: auto
init_refiner: null
plateau_stop: null
predictor_plateau_stop: null
distill_plateau_stop: null
optim:
  lr: 0.00025
  weight_decay: 0.0
  warmup_frac: 0.1
  ema_decay: null
  ema_warmup: 10.0
  bn_batches: 16
  alpha_batches: 1
  alpha_scale: 1.0
deploy:
  'n': 4
  m: 2
  agg: mean
eval:
  'n': 4
  m: 2
  val_n: 2
  predictor_val_n: 0
  val_m: 2
  horizons:
  - 0.5
  - 1.0
  - 1.5
  - 2.0
  penetration_radius: 0.05
  shrink_grid:
  - 0.0
  - 0.5
  - 1.0
  batch_size: 8
  knn: true
  knn_stride: 15
  timing_warmup: 1
  timing_runs: 2
  splits:
  - val
  - test
  device: auto
data:
  _target_: prediflow.data.datamodule.HRCDataModule
  _recursive_: false
  name: hrc_sim_tiny
  source:
    _target_: prediflow.data.sim.simulate_study
    n_trials: 10
    trial_seconds: 60.0
    fps: 60.0
    split:
    - 8
    - 1
    - 1
    n_subjects: 3
    seed: 0
    noise_std: 0.003
  cache_dir: .cache/prediflow/data
  fps: 60.0
  obs_seconds: 0.5
  pred_seconds: 2.0
  n_dct: 20
  n_joints: 24
  n_keypoints: 8
  robot_links: chain
  stride_seconds: 0.5
  samples_per_epoch: 64
  batch_size: 32
  eval_batch_size: 16
  num_workers: 0
  mm_threshold: 0.2
  augment:
    p_rotate: 0.5
    p_mirror_x: 0.5
    p_mirror_y: 0.5
  max_eval_windows: 12
  seed: 0
predictor:
  teacher:
    name: transfusion
    ckpt: auto
    seed: null
    net:
      data_scale: 0.1
      _target_: prediflow.models.predictors.transfusion.TransFusion
      latent: 32
      depth: 1
      n_heads: 8
      ff_dim: 32
      dropout: 0.2
      noise_steps: 1000
      ddim_steps: 5
      p_uncond: 0.2
      prediction: eps
      grid_frac: 0.0
    train:
      mode: data
      max_epochs: 1
      lr: 0.001
      warmup_frac: 0.01
      ema_decay: 0.995
      val_n: 0
      plateau: null
  name: swiftdiff
  ckpt: auto
  seed: null
  net:
    data_scale: 0.1
    _target_: prediflow.models.predictors.swiftdiff.SwiftDiff
    latent: 32
    depth: 1
    dropout: 0.2
    noise_steps: 1000
    ddim_steps: 50
    loss_mode: x0
    eps_skip: true
  train:
    mode: distill
    two_stage: true
    max_epochs: 1
    lr: 0.001
    warmup_frac: 0.01
    ema_decay: 0.995
    target_bank: null
    val_n: 0
    plateau: null
    one_step:
      max_epochs: 1
      lr: 0.0001
      warmup_frac: 0.01
      ema_decay: 0.995
      target_bank: null
refiner:
  name: flow
  net:
    _target_: prediflow.models.refiners.flow.FlowRefiner
    latent: 32
    depth: 1
    n_heads: 2
    ff_dim: 32
    dropout: 0.0
    n_steps: 1
    solver: euler
    t_scale: 1000.0
    param: velocity
    grid_frac: 0.0
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: null
  max_epochs: 1
  accelerator: cpu
  devices: 1
  precision: 32-true
  gradient_clip_val: 1.0
  log_every_n_steps: 1
  check_val_every_n_epoch: 1
  num_sanity_val_steps: 0
  reload_dataloaders_every_n_epochs: 1
  deterministic: false
  enable_model_summary: false
  enable_progress_bar: false
logger:
  csv:
    _target_: prediflow.lit.csv_logger.ResumableCSVLogger
    save_dir: null
    name: csv
    version: ''
callbacks:
  progress: null
paths:
  root_dir: .
  cache_dir: .cache/prediflow
  output_dir: null
size:
  refiner:
    latent: 32
    depth: 1
    n_heads: 2
    ff_dim: 32
  gcn:
    hidden: 16
    num_stage: 1
  transfusion:
    latent: 32
    depth: 1
    ff_dim: 32
  humanmac:
    latent: 32
    depth: 2
    ff_dim: 32
  swiftdiff:
    latent: 32
    depth: 1
  dlow:
    nz: 8
    hidden: 16
recipe:
  refiner:
    dropout: 0.0
    grid_frac: 0.0
  gcn:
    dropout: 0.0
  transfusion:
    epochs: 1
    lr: 0.001
    ddim_steps: 5
    prediction: eps
    grid_frac: 0.0
    p_uncond: 0.2
    dropout: 0.2
  humanmac:
    epochs: 1
    lr: 0.001
    ddim_steps: 5
    prediction: eps
  swiftdiff:
    distill_epochs: 1
    data_epochs: 1
    one_step_epochs: 1
    lr: 0.001
    data_lr: 0.001
    two_stage: true
    target_bank: null
  dlow:
    vae_epochs: 1
    mapping_epochs: 1
    vae_epoch_windows: null
    mapping_epoch_windows: null
