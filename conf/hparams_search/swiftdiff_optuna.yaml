# @package _global_
# Bayesian optimisation of the SwiftDiff student (depth, width, learning rate) for accuracy and
# measured inference time, as a multi-objective study (Pareto front of val median ADE vs. the
# time of 1 observation -> 50 predictions).
#   python pretrain.py -m hparams_search=swiftdiff_optuna experiment=cpu
# Stored in sqlite and resumable: n_trials is the study's total (ResumeOptunaStudy), so rerunning
# the same command finishes an interrupted study (completed trials are kept, the interrupted one is
# run again) and raising n_trials by k runs k more. The Pareto front of the whole study is written
# to <sweep dir>/optimization_results.yaml (solutions: trial number, params, values in the order
# of optimized_metric).
# The sampler is TPE (multi-objective in optuna 2.10; MOTPE is deprecated) guarded against
# optuna#3670: stock TPE hangs forever after the first trial when n_startup_trials <= 1.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

optimized_metric: [val/ade_median, timing/predictor_s]

hydra:
  mode: MULTIRUN
  callbacks:
    make_study_dir:
      _target_: prediflow.tasks.hydra_callbacks.MakeDirs
      dirs: ["${paths.cache_dir}"]
    resume_study:
      _target_: prediflow.tasks.hydra_callbacks.ResumeOptunaStudy
  sweeper:
    storage: sqlite:///${paths.cache_dir}/optuna.db
    study_name: swiftdiff_student
    n_jobs: 1
    direction: [minimize, minimize]
    n_trials: 8
    sampler:
      _target_: prediflow.tasks.hydra_callbacks.MultiObjectiveTPESampler
      seed: ${seed}
      n_startup_trials: 3
    params:
      size.swiftdiff.depth: choice(1, 2, 3, 4, 6)
      size.swiftdiff.latent: choice(64, 128, 256)
      predictor.train.lr: tag(log, interval(1e-4, 3e-3))
