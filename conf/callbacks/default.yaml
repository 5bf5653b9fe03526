checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch{epoch:03d}"
  auto_insert_metric_name: false
  # Every epoch's end overwrites last.ckpt, so an interrupted run resumes with ckpt_path=...
  save_last: true
  save_top_k: 1
  monitor: val/ade_median
  mode: min
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress:
  _target_: lightning.pytorch.callbacks.RichProgressBar
