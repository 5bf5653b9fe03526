# Train (or distil) a predictor of the zoo and evaluate it.
#   python pretrain.py predictor=transfusion
#   python pretrain.py predictor=swiftdiff            # distils the TransFusion teacher (auto)
defaults:
  - _self_
  - data: hrc_sim
  - predictor: swiftdiff
  - trainer: default
  - logger: default
  - callbacks: default
  - paths: default
  - hydra: default
  - size: paper
  - recipe: paper
  - experiment: null
  - hparams_search: null
  - sweep: null

# Every sweep lives in sweeps/ (sweeps/README.md): the table grids in sweeps/sweep/
# (python train.py -m sweep=refiners), the Optuna studies in sweeps/hparams_search/.
hydra:
  searchpath:
    - file://sweeps

task_name: pretrain
seed: 0
# torch intra-op threads for this run (null: torch's default, one per core). On a shared, loaded
# machine 1 can beat 2 (scripts/bench_train.py measures it).
threads: null
# train: fit then evaluate; eval: evaluate predictor.ckpt only.
mode: train
robot_cond: false
agg: mean
ckpt_path: null
# auto: a stage's training continues from its last.ckpt (written every epoch) after a kill.
resume: auto
# Stop the refiner's training once its val curve is flat: the best val
# value of the last window_frac of training is < tol below the best before it (the project's
# convergence criterion, prediflow/metrics/convergence.py), never before min_frac of the planned
# steps; the best weights are kept. null: train max_epochs. experiment=cpu switches it on.
plateau_stop: null
# The same for predictor stages (teacher, student, zoo), on their own val metric: for a sampler
# the median ADE is the wrong target (a calibrated sampler's median draw is farther from the truth
# than the held pose on hrc_sim), so the CPU recipe watches the ADE of its sample mean
# (val/ade_mean; val/energy_score and val/ade_best are logged too). null: train max_epochs.
predictor_plateau_stop: null
# The same for a distilled student (predictor=swiftdiff): its val/loss is its distillation loss
# against the teacher's samples on held-out windows, which goes on falling (its spread still
# growing) after its sample mean has reached the teacher's. null: train max_epochs.
distill_plateau_stop: null
refiner: null
# Sample the (diffusion) predictor with this many DDIM steps at evaluation (null: as trained),
# e.g. eval_ddim_steps=100 to time the 100-step teacher of the SwiftDiff comparison.
eval_ddim_steps: null

eval:
  n: 50
  m: 1
  # Device of the evaluation: auto (the trainer's accelerator), or cpu, cuda, cuda:1, ...
  device: auto
  val_n: 10
  # Samples per window of a predictor's per-epoch validation (val/ade_*, val/energy_score;
  # 0: val/loss only). experiment=cpu uses 8.
  predictor_val_n: 0
  val_m: 1
  horizons: [0.5, 1.0, 1.5, 2.0]
  penetration_radius: 0.05
  shrink_grid: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
  # Nearest-neighbour reference (baselines.knn, knn_mean; see conf/train.yaml).
  knn: true
  knn_stride: 15
  timing_warmup: 5
  timing_runs: 20
  splits: [val, test]
