# Evaluate a trained model file: full metrics + inference timing.
#   python evaluate.py ckpt=<run>/checkpoints/prediflow.pt               # its own data, val+test
#   python evaluate.py ckpt=... data=npz data.source.root=DIR splits=[all]  # another folder
defaults:
  - _self_
  # null: the data the model file was trained on (conf/data/<dataset or its stored name>.yaml,
  # with its stored values). data=<name> (with data.source.root=DIR, ...) evaluates on other
  # data of the same layout (joints, keypoints, fps, window lengths): the window protocol comes
  # from the model, everything else from conf/data/<name>.yaml and your overrides.
  - data: null
  - paths: default
  - hydra: default
  # Evaluation sweeps of sweeps/sweep/ (python evaluate.py -m sweep=aggregation ckpt=...).
  - sweep: null

hydra:
  searchpath:
    - file://sweeps

task_name: evaluate
seed: 0
# torch intra-op threads for this run (null: torch's default, one per core). On a shared, loaded
# machine 1 can beat 2 (scripts/bench_train.py measures it).
threads: null
# The model file to evaluate: a pipeline model file, <run>/checkpoints/prediflow.pt of train.py
# (read with weights_only=True; it carries its config, data signature and window protocol).
# Not accepted: Lightning's training checkpoint <run>/checkpoints/last.ckpt (resume training with
# ckpt_path=... instead) and a predictor file (predictor.pt of pretrain.py: evaluate it with
# `python pretrain.py mode=eval predictor=<name> predictor.ckpt=<file>`).
ckpt: ???
# conf/data/<name>.yaml of the model's own data, with its stored values (another folder: data=).
# null: the dataset the model file was trained on.
dataset: null
# Override the evaluation protocol stored in the checkpoint (null: keep it).
n: null
m: null
agg: null
n_steps: null
max_eval_windows: null
# Windows per forward pass (null: the model's eval.batch_size, 8 when it has none).
batch_size: null
# Any of val, test, all (all: every window of every trial, whatever its split).
splits: [val, test]
# Where the evaluation runs: auto (CUDA if available, else cpu), cpu, cuda, cuda:1, ...
# metrics.json's config.device records the device used.
device: auto
