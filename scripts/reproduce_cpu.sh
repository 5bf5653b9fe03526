#!/usr/bin/env bash
# Every CPU-scale result in docs/results.md, end to end on the simulated study (2-core CPU:
# a few hours). Predictors are trained once and cached under .cache/prediflow/predictors; the
# refiner runs reuse the cached SwiftDiff (predictor.ckpt=auto).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${OUT:-multirun/cpu}
export WANDB_MODE=offline

# Table II, predictor rows: the four predictors of the zoo (TransFusion is SwiftDiff's teacher).
$PY pretrain.py -m sweep=predictors experiment=cpu hydra.sweep.dir=$OUT/predictors
# The 100-step teacher, for the SwiftDiff speed-up (same weights, 100 DDIM steps at evaluation).
$PY pretrain.py predictor=transfusion experiment=cpu mode=eval eval_ddim_steps=100 \
  hydra.run.dir=$OUT/predictors/transfusion_ddim100
# SwiftDiff's student trained directly on data, for comparison with distillation.
$PY pretrain.py predictor=swiftdiff predictor.train.mode=data experiment=cpu \
  hydra.run.dir=$OUT/predictors/swiftdiff_direct

# Tables I and II, refiner rows: the six-job comparison, plus the predictor-only row.
$PY train.py -m experiment=cpu refiner=flow,det,gcn robot_cond=true,false \
  hydra.sweep.dir=$OUT/refiners
$PY train.py experiment=cpu refiner=none hydra.run.dir=$OUT/refiners/none

# Table III: the trained PrediFlow model evaluated with agg=all (no retraining), and the
# multi-step ablation the paper does not have.
CKPT=$(ls -d $OUT/refiners/*refiner=flow,robot_cond=true*/checkpoints/prediflow.pt | head -1)
$PY evaluate.py ckpt=$CKPT agg=all hydra.run.dir=$OUT/refiners/flow_agg_all
$PY evaluate.py ckpt=$CKPT n_steps=8 agg=all hydra.run.dir=$OUT/refiners/flow_steps8_agg_all

$PY -m prediflow.report $OUT/predictors --out $OUT/predictors
$PY -m prediflow.report $OUT/refiners --out $OUT/refiners
