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
  alpha_batches: 8
  alpha_scale: 1.0
deploy:
  'n': 50
  m: 10
  agg: mean
eval:
  'n': 50
  m: 10
  val_n: 10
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
  - 0.1
  - 0.2
  - 0.3
  - 0.4
  - 0.5
  - 0.6
  - 0.7
  - 0.8
  - 0.9
  - 1.0
  batch_size: 8
  knn: true
  knn_stride: 15
  timing_warmup: 5
  timing_runs: 20
  splits:
  - val
  - test
  device: auto
data:
  _target_: prediflow.data.datamodule.HRCDataModule
  _recursive_: false
  name: hrc_sim
  source:
    _target_: prediflow.data.sim.simulate_study
    n_trials: 32
    trial_seconds: 280.0
    fps: 60.0
    split:
    - 24
    - 4
    - 4
    n_subjects: 8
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
  samples_per_epoch: 50000
  batch_size: 64
  eval_batch_size: 64
  num_workers: 0
  mm_threshold: 0.2
  augment:
    p_rotate: 0.5
    p_mirror_x: 0.5
    p_mirror_y: 0.5
  max_eval_windows: null
  seed: 0
predictor:
  teacher:
    name: transfusion
    ckpt: auto
    seed: null
    net:
      data_scale: 0.1
      _target_: prediflow.models.predictors.transfusion.TransFusion
      latent: 512
      depth: 13
      n_heads: 8
      ff_dim: 1024
      dropout: 0.2
      noise_steps: 1000
      ddim_steps: 100
      p_uncond: 0.2
      prediction: eps
      grid_frac: 0.0
    train:
      mode: data
      max_epochs: 3000
      lr: 0.0003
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
    latent: 896
    depth: 10
    dropout: 0.2
    noise_steps: 1000
    ddim_steps: 50
    loss_mode: x0
    eps_skip: true
  train:
    mode: distill
    two_stage: true
    max_epochs: 500
    lr: 0.0003
    warmup_frac: 0.01
    ema_decay: 0.995
    target_bank: null
    val_n: 0
    plateau: null
    one_step:
      max_epochs: 500
      lr: 0.0001
      warmup_frac: 0.01
      ema_decay: 0.995
      target_bank: null
refiner:
  name: flow
  net:
    _target_: prediflow.models.refiners.flow.FlowRefiner
    latent: 512
    depth: 7
    n_heads: 8
    ff_dim: 1024
    dropout: 0.2
    n_steps: 1
    solver: euler
    t_scale: 1000.0
    param: velocity
    grid_frac: 0.0
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: null
  max_epochs: 1000
  accelerator: auto
  devices: 1
  precision: 32-true
  gradient_clip_val: 1.0
  log_every_n_steps: 20
  check_val_every_n_epoch: 1
  num_sanity_val_steps: 0
  reload_dataloaders_every_n_epochs: 1
  deterministic: false
  enable_model_summary: false
logger:
  csv:
    _target_: prediflow.lit.csv_logger.ResumableCSVLogger
    save_dir: null
    name: csv
    version: ''
  wandb:
    _target_: prediflow.report.wandb_run.WandbRunLogger
    save_dir: null
    project: prediflow
    name: null
    group: train
    offline: true
    log_model: false
    media: true
    media_windows: 2
    media_samples: 3
    media_every: 10
callbacks:
  checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: None/checkpoints
    filename: epoch{epoch:03d}
    auto_insert_metric_name: false
    save_last: false
    save_top_k: 1
    monitor: val/ade_median
    mode: min
  lr_monitor:
    _target_: lightning.pytorch.callbacks.LearningRateMonitor
    logging_interval: step
  progress:
    _target_: prediflow.lit.heartbeat.progress_bar
    interval_s: 15
    every_n_batches: null
paths:
  root_dir: .
  cache_dir: .cache/prediflow
  output_dir: null
size:
  refiner:
    latent: 512
    depth: 7
    n_heads: 8
    ff_dim: 1024
  gcn:
    hidden: 256
    num_stage: 12
  transfusion:
    latent: 512
    depth: 13
    ff_dim: 1024
  humanmac:
    latent: 512
    depth: 8
    ff_dim: 1024
  swiftdiff:
    latent: 896
    depth: 10
  dlow:
    nz: 128
    hidden: 128
recipe:
  refiner:
    dropout: 0.2
    grid_frac: 0.0
  gcn:
    dropout: 0.5
  transfusion:
    epochs: 3000
    lr: 0.0003
    ddim_steps: 100
    prediction: eps
    grid_frac: 0.0
    p_uncond: 0.2
    dropout: 0.2
  humanmac:
    epochs: 1000
    lr: 0.0003
    ddim_steps: 100
    prediction: eps
  swiftdiff:
    distill_epochs: 500
    data_epochs: 500
    one_step_epochs: 500
    lr: 0.0003
    data_lr: 0.0003
    two_stage: true
    target_bank: null
  dlow:
    vae_epochs: 500
    mapping_epochs: 500
    vae_epoch_windows: 5000
    mapping_epoch_windows: 1000
