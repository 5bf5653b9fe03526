# @package _global_
# Bayesian optimisation of the SwiftDiff student (depth, width, learning rate) for accuracy and
# measured inference time, as a multi-objective study (Pareto front of val median ADE vs. the
# time of 1 observation -> 50 predictions).
#   python pretrain.py -m hparams_search=swiftdiff_optuna experiment=cpu
# Stored in sqlite and resumable: n_trials is the study's total, so rerunning the same command
# finishes an interrupted study (completed trials are kept, the interrupted one is run again) and
# raising n_trials by k runs k more. The Pareto front of the whole study is written to
# <sweep dir>/optimization_results.yaml (solutions: trial number, params, values in the order of
# optimized_metric). The sampler is Optuna's TPE, multi-objective as it is (docs/sweeps.md).
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

optimized_metric: [val/ade_median, timing/predictor_s]

hydra:
  mode: MULTIRUN
  sweeper:
    storage: sqlite:///${paths.cache_dir}/optuna.db
    study_name: swiftdiff_student
    n_jobs: 1
    direction: [minimize, minimize]
    n_trials: 8
    objectives: ${optimized_metric}
    sampler:
      seed: ${seed}
      n_startup_trials: 3
    params:
      size.swiftdiff.depth: choice(1, 2, 3, 4, 6)
      size.swiftdiff.latent: choice(64, 128, 256)
      predictor.train.lr: tag(log, interval(1e-4, 3e-3))
