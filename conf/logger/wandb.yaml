wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  save_dir: ${paths.output_dir}
  project: prediflow
  name: ${task_name}
  group: ${task_name}
  # Offline by default: `logger.wandb.offline=false` (after `wandb login`) to go online.
  offline: true
  log_model: false
