wandb:
  # Lightning's WandbLogger, with the val curves drawn per epoch and the end-of-run tables and
  # media below (prediflow/report/wandb_run.py; docs/report.md "W&B").
  _target_: prediflow.report.wandb_run.WandbRunLogger
  save_dir: ${paths.output_dir}
  project: prediflow
  # null: named after the run, "<task> <overrides>" (e.g. "train experiment=cpu refiner=det",
  # prediflow.tasks.common.run_label); predictor stages trained inside a run get
  # "<run> / <stage>" and their own offline run in the stage's folder.
  name: null
  group: ${task_name}
  # Offline by default: `logger.wandb.offline=false` (after `wandb login`) to go online.
  offline: true
  log_model: false
  # At the end of a train / pretrain / evaluate run the results tables of metrics.json are
  # logged as W&B tables; with media, also a GIF and a snapshot strip of media_windows
  # representative test windows (media_samples samples each, every media_every-th frame; a few
  # seconds on a CPU; the files stay in <run>/viz/). logger.wandb.media=false: tables only.
  media: true
  media_windows: 2
  media_samples: 3
  media_every: 10
