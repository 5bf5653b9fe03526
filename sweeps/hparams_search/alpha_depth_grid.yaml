# @package _global_
# The α/depth ablation as a grid (every point once): the flow refiner with the robot at the CPU
# recipe, its residual scale α times 0.25, 1 and 4 (optim.alpha_scale; 1 = the estimated α of
# paper §III-B) at depth 1 and 3 (size.refiner.depth; 3 is experiment=cpu's). Results:
# docs/results.md, "The α/depth ablation".
#   python train.py -m hparams_search=alpha_depth_grid experiment=cpu
# Same study machinery as alpha_depth.yaml (sqlite in the cache dir, resumes where it stopped);
# `python -m prediflow.report.study` renders it.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: grid

optimized_metric: val/ade_median

# Every point trains the same 32 epochs (1024 steps), the budget in which this refiner reaches
# its plateau at the CPU recipe (docs/results.md, stop 15: +0.9 % over the last quarter), with no
# early stop, so the points compare at one budget; each run's metrics.json still records its
# plateau verdict (convergence).
trainer:
  max_epochs: 32
plateau_stop: null

hydra:
  mode: MULTIRUN
  sweeper:
    storage: sqlite:///${paths.cache_dir}/optuna.db
    study_name: prediflow_alpha_depth_grid
    n_jobs: 1
    direction: minimize
    n_trials: 6
    objectives: ${optimized_metric}
    sampler:
      seed: ${seed}
    params:
      optim.alpha_scale: choice(0.25, 1.0, 4.0)
      size.refiner.depth: choice(1, 3)
