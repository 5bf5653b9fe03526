# Train a refiner on top of a frozen predictor, then evaluate it (docs/design.md §2).
#   python train.py                                   # flow refiner, robot_cond=true, hrc_sim
#   python train.py -m refiner=flow,det,gcn robot_cond=true,false
defaults:
  - _self_
  - data: hrc_sim
  - predictor: swiftdiff
  - refiner: flow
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

task_name: train
seed: 0
# torch intra-op threads for this run (null: torch's default, one per core). On a shared, loaded
# machine 1 can beat 2 (scripts/bench_train.py measures it).
threads: null
# Condition the refiner on the observed robot (or partner) motion. Every refiner honours it.
robot_cond: true
# Residual aggregation at inference: mean (the paper's default) or all.
agg: mean
# Resume an interrupted run from this Lightning checkpoint (e.g. <run>/checkpoints/last.ckpt).
ckpt_path: null
# auto: a rerun into the same output folder continues where it stopped: from last.ckpt (written
# every epoch), or straight to the evaluation when prediflow.pt of the same config is complete.
# false: always train from scratch.
resume: auto
# Start the refiner from the refiner of a pipeline model file (a warm start), e.g. refiner=meanflow
# from a refiner=flow run's checkpoints/prediflow.pt: tensors the file lacks keep their init,
# alpha comes with the weights. Same data required. null: from scratch.
init_refiner: null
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

optim:
  lr: 2.5e-4
  weight_decay: 0.0
  # Linear warm-up over this fraction of all steps, then cosine annealing (paper: 100/1000 epochs).
  warmup_frac: 0.1
  # EMA of the refiner weights used for evaluation (null: off).
  ema_decay: null
  # EMA warm-up: decay min(ema_decay, (1+t)/(ema_warmup+t)) at step t, so a short run's EMA is
  # never near the random init (0: off). Predictor stages read predictor.train.ema_warmup (10).
  ema_warmup: 10.0
  # An EMA refiner with BatchNorm (the GCN): its running statistics are re-estimated for the
  # EMA weights on the last this many training batches before each validation, as SWA does for
  # averaged weights (copied from the live weights they cost the GCN ~10 % val median ADE;
  # docs/results.md, "Stop 23"). 0: copy them.
  bn_batches: 16
  # Training batches used to estimate alpha (the residual scale) before training.
  alpha_batches: 8
  # Multiplies the estimated alpha (1.0 = unit-variance residuals, the paper's choice); the
  # alpha_depth sweep varies it.
  alpha_scale: 1.0

# What a deployed model samples when predict() / StreamingPredictor get no n, m, agg; recorded in
# the model file (prediflow.pipeline.Deployment). By default the evaluation's N, M;
# experiment=realtime_cpu sets the N x M that meets 60 Hz on 2 CPU cores (docs/performance.md).
deploy:
  n: ${eval.n}
  m: ${eval.m}
  agg: ${agg}

eval:
  # N coarse predictions per observation and M residuals per coarse prediction (paper: 50, 10).
  n: 50
  m: 10
  # Smaller N, M for the per-epoch validation logged during training.
  val_n: 10
  # Samples per window of a predictor's per-epoch validation (val/ade_*, val/energy_score;
  # 0: val/loss only). experiment=cpu uses 8.
  predictor_val_n: 0
  val_m: 2
  horizons: [0.5, 1.0, 1.5, 2.0]
  penetration_radius: 0.05
  # Shrinkage factors tried on the validation split for the "shrunk toward the mean" baseline
  # (the other splits score the chosen one only).
  shrink_grid: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
  # Windows per forward pass of the final evaluation (evaluate.py: batch_size=). The noise is
  # drawn batch after batch, so another size draws other noise (like another seed); on a CPU
  # 8 is as fast as larger batches, a GPU wants more (e.g. 64).
  batch_size: 8
  # Nearest-neighbour reference (prediflow/knn.py): the futures of the n training windows with
  # the closest observed human motion as n samples, and their mean (baselines.knn, knn_mean).
  # Fitted once per evaluation on the train windows every knn_stride frames.
  knn: true
  knn_stride: 15
  # Inference-time protocol: 1 observation -> n predictions, warm-up, mean over runs.
  timing_warmup: 5
  timing_runs: 20
  splits: [val, test]
  # Device of the final evaluation (after fit Lightning leaves the model on the CPU): auto (the
  # trainer's accelerator: cuda for trainer=gpu/ddp, else cpu), or cpu, cuda, cuda:1, ...
  device: auto
