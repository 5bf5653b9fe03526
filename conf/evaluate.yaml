# Evaluate a trained refiner checkpoint: full metrics + inference timing.
#   python evaluate.py ckpt=path/to/refiner.ckpt
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: evaluate
seed: 0
ckpt: ???
# conf/data/<name>.yaml to evaluate on; null: the dataset the model file was trained on.
dataset: null
# Override the evaluation protocol stored in the checkpoint (null: keep it).
n: null
m: null
agg: null
n_steps: null
max_eval_windows: null
splits: [val, test]
