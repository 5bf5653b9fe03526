checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch{epoch:03d}"
  auto_insert_metric_name: false
  # The best epoch by val median ADE. last.ckpt is not this callback's: the run always adds
  # prediflow.lit.resume.EpochCheckpoint, which rewrites it at every epoch end (random states
  # included), whether or not the val metric improved.
  save_last: false
  save_top_k: 1
  monitor: val/ade_median
  mode: min
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress:
  _target_: lightning.pytorch.callbacks.RichProgressBar
