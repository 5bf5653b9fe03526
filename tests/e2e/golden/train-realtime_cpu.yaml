task_name: train
seed: 0
threads: null
robot_cond: true
agg: mean
ckpt_path: null
resume: auto
init_refiner: null
plateau_stop:
  monitor: val/ade_median
  window_frac: 0.25
  tol: 0.01
  min_frac: 0.25
predictor_plateau_stop:
  monitor: val/ade_mean
  window_frac: 0.25
  tol: 0.01
  min_frac: 0.25
distill_plateau_stop:
  monitor: val/loss
  window_frac: 0.25
  tol: 0.01
  min_frac: 0.25
optim:
  lr: 0.002
  weight_decay: 0.0
  warmup_frac: 0.05
  ema_decay: 0.99
  ema_warmup: 10.0
  bn_batches: 16
  alpha_batches: 8
  alpha_scale: 1.0
deploy:
  'n': 10
  m: 1
  agg: mean
eval:
  'n': 10
  m: 1
  val_n: 10
  predictor_val_n: 8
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
  samples_per_epoch: 8192
  batch_size: 256
  eval_batch_size: 64
  num_workers: 0
  mm_threshold: 0.2
  augment:
    p_rotate: 0.0
    p_mirror_x: 0.0
    p_mirror_y: 0.0
  max_eval_windows: 160
  seed: 0
predictor:
  teacher:
    name: transfusion
    ckpt: auto
    seed: null
    net:
      data_scale: 0.1
      _target_: prediflow.models.predictors.transfusion.TransFusion
      latent: 128
      depth: 3
      n_heads: 8
      ff_dim: 256
      dropout: 0.0
      noise_steps: 1000
      ddim_steps: 20
      p_uncond: 0.0
      prediction: x0
      grid_frac: 0.5
    train:
      mode: data
      max_epochs: 120
      lr: 0.001
      warmup_frac: 0.01
      ema_decay: 0.995
      val_n: 8
      plateau:
        monitor: val/ade_mean
        window_frac: 0.25
        tol: 0.01
        min_frac: 0.25
  name: swiftdiff
  ckpt: auto
  seed: null
  net:
    data_scale: 0.1
    _target_: prediflow.models.predictors.swiftdiff.SwiftDiff
    latent: 128
    depth: 3
    dropout: 0.2
    noise_steps: 1000
    ddim_steps: 50
    loss_mode: x0
    eps_skip: true
  train:
    mode: distill
    two_stage: false
    max_epochs: 64
    lr: 0.003
    warmup_frac: 0.01
    ema_decay: 0.995
    target_bank: 16384
    val_n: 8
    plateau:
      monitor: val/loss
      window_frac: 0.25
      tol: 0.01
      min_frac: 0.25
    one_step:
      max_epochs: 4
      lr: 0.0001
      warmup_frac: 0.01
      ema_decay: 0.995
      target_bank: null
refiner:
  name: flow
  net:
    _target_: prediflow.models.refiners.flow.FlowRefiner
    latent: 128
    depth: 3
    n_heads: 4
    ff_dim: 256
    dropout: 0.0
    n_steps: 1
    solver: euler
    t_scale: 1000.0
    param: velocity
    grid_frac: 0.5
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: null
  max_epochs: 120
  accelerator: cpu
  devices: 1
  precision: 32-true
  gradient_clip_val: 1.0
  log_every_n_steps: 8
  check_val_every_n_epoch: 2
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
    latent: 128
    depth: 3
    n_heads: 4
    ff_dim: 256
  gcn:
    hidden: 128
    num_stage: 2
  transfusion:
    latent: 128
    depth: 3
    ff_dim: 256
  humanmac:
    latent: 128
    depth: 2
    ff_dim: 256
  swiftdiff:
    latent: 128
    depth: 3
  dlow:
    nz: 32
    hidden: 64
recipe:
  refiner:
    dropout: 0.0
    grid_frac: 0.5
  gcn:
    dropout: 0.1
  transfusion:
    epochs: 120
    lr: 0.001
    ddim_steps: 20
    prediction: x0
    grid_frac: 0.5
    p_uncond: 0.0
    dropout: 0.0
  humanmac:
    epochs: 48
    lr: 0.001
    ddim_steps: 20
    prediction: x0
  swiftdiff:
    distill_epochs: 64
    data_epochs: 48
    one_step_epochs: 4
    lr: 0.003
    data_lr: 0.001
    two_stage: false
    target_bank: 16384
  dlow:
    vae_epochs: 40
    mapping_epochs: 1
    vae_epoch_windows: null
    mapping_epoch_windows: null
