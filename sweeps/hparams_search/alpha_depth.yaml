# @package _global_
# Optuna ablation of the flow refiner's residual scale and depth (paper §III-B: alpha makes the
# residuals unit-variance; this sweep asks how much that matters, and how deep the net must be).
#   python train.py -m hparams_search=alpha_depth experiment=cpu
# The study lives in sqlite (the cache dir) and n_trials is the study's total: rerunning the
# command finishes an interrupted study (the interrupted trial runs again), raising n_trials by k
# runs k more, and <sweep dir>/optimization_results.yaml holds the best trial of the whole study.
# hydra.sweeper.storage=journal:///shared/fs/optuna.log keeps it in a journal file instead
# (docs/sweeps.md).
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

optimized_metric: val/ade_median

hydra:
  mode: MULTIRUN
  sweeper:
    storage: sqlite:///${paths.cache_dir}/optuna.db
    study_name: prediflow_alpha_depth
    n_jobs: 1
    direction: minimize
    n_trials: 12
    objectives: ${optimized_metric}
    sampler:
      seed: ${seed}
      n_startup_trials: 4
    params:
      optim.alpha_scale: tag(log, interval(0.1, 10.0))
      size.refiner.depth: choice(1, 3, 5, 7)
