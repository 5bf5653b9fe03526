# Microsecond-resolution run dirs so parallel launches never collide.
run:
  dir: outputs/${task_name}/${now:%Y-%m-%d_%H-%M-%S-%f}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S-%f}
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      # sweep: a named sweep's jobs are named by the values it sweeps, not by the sweep's name.
      exclude_keys: [hydra.sweep.dir, hydra.run.dir, paths.cache_dir, logger, trainer.accelerator, sweep]
