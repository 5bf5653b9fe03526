#!/usr/bin/env bash
# Every CPU-scale result in docs/results.md, end to end on the simulated study. Not timed whole
# at the converged recipes: from the stage times of stops 19-20 it is ~3.7 h on 2 cores
# (docs/results.md, "Stop 20"). Predictors are trained once and cached under .cache/prediflow/;
# the refiner runs reuse the cached SwiftDiff (predictor.ckpt=auto).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${OUT:-multirun/cpu}
export WANDB_MODE=offline

# The named sweeps of sweeps/sweep/ are called by name, never re-spelt here.
# Tables I and II (refiner rows): the six-job comparison (sweeps/sweep/refiners.yaml). The first
# job distils SwiftDiff from TransFusion (cached for the others), then each job trains and
# evaluates one refiner.
$PY train.py -m sweep=refiners experiment=cpu hydra.sweep.dir=$OUT/refiners
# The predictor-only row with the same protocol.
$PY train.py experiment=cpu refiner=none hydra.run.dir=$OUT/refiners/none
# PrediFlow with the paper's uniform training times (recipe=cpu draws half of them at t = 0).
$PY train.py experiment=cpu refiner=flow recipe.refiner.grid_frac=0.0 \
  hydra.run.dir=$OUT/refiners/flow_uniform_t
# Table III: the trained PrediFlow model re-evaluated with agg=mean and agg=all (no retraining,
# sweeps/sweep/aggregation.yaml), and with more Euler steps (an option the paper does not have).
CKPT=$(ls $OUT/refiners/*refiner=flow,robot_cond=[Tt]rue/checkpoints/prediflow.pt | head -1)
# Test split only; S = N M = 500 samples per window makes these the slowest evaluations.
$PY evaluate.py -m sweep=aggregation "ckpt='$CKPT'" "splits=[test]" \
  hydra.sweep.dir=$OUT/refiners 'hydra.sweep.subdir=flow_agg_${agg}'
$PY evaluate.py "ckpt='$CKPT'" n_steps=8 agg=all "splits=[test]" \
  hydra.run.dir=$OUT/refiners/flow_steps8_agg_all


# Table II (predictor rows): the predictors of sweeps/sweep/predictors.yaml, split by what the
# cache holds. TransFusion and SwiftDiff are the cached ones above (mode=eval); HumanMAC and DLow
# are trained here; SwiftDiff on data below, with its timing run.
$PY pretrain.py -m experiment=cpu mode=eval predictor=transfusion,swiftdiff \
  hydra.sweep.dir=$OUT/predictors
# HumanMAC stops on its val median: on its val sample mean the rule stopped it at its floor
# (384 steps) with every val number still falling (docs/results.md, "Stop 23"). DLow does not
# read predictor_plateau_stop.
$PY pretrain.py -m experiment=cpu predictor=humanmac,dlow predictor_plateau_stop.monitor=val/ade_median \
  hydra.sweep.dir=$OUT/predictors_trained
# The 100-step teacher (same weights, 100 DDIM steps) for SwiftDiff's speed-up, on 40 windows.
$PY pretrain.py experiment=cpu mode=eval predictor=transfusion eval_ddim_steps=100 \
  data.max_eval_windows=40 hydra.run.dir=$OUT/predictors/transfusion_ddim100
# SwiftDiff's student trained directly on data (48 epochs), for comparison with distillation.
# Each SwiftDiff trained here is timed by a mode=eval run of its cached model file (the table's
# row; the report keeps the first of two runs of one config, by path), like the cached ones above.
$PY pretrain.py experiment=cpu predictor=swiftdiff_data hydra.run.dir=$OUT/swiftdiff_training/direct
$PY pretrain.py experiment=cpu mode=eval predictor=swiftdiff_data \
  hydra.run.dir=$OUT/predictors/swiftdiff_direct
# The diffusion predictors' other parameterisations: the paper's noise (eps) and the velocity (v);
# the CPU recipe's default is clean data (x0, conf/recipe/cpu.yaml), trained above. For each, a
# SwiftDiff distilled from that teacher, and the teacher at 100 DDIM steps.
for P in eps v; do
  $PY pretrain.py experiment=cpu predictor=transfusion recipe.transfusion.prediction=$P \
    hydra.run.dir=$OUT/predictors_$P/transfusion
  $PY pretrain.py experiment=cpu predictor=humanmac recipe.humanmac.prediction=$P \
    hydra.run.dir=$OUT/predictors_$P/humanmac
  $PY pretrain.py experiment=cpu predictor=swiftdiff recipe.transfusion.prediction=$P \
    hydra.run.dir=$OUT/swiftdiff_training/${P}_teacher
  $PY pretrain.py experiment=cpu mode=eval predictor=swiftdiff recipe.transfusion.prediction=$P \
    hydra.run.dir=$OUT/predictors_$P/swiftdiff
  $PY pretrain.py experiment=cpu mode=eval predictor=transfusion recipe.transfusion.prediction=$P \
    eval_ddim_steps=100 data.max_eval_windows=40 hydra.run.dir=$OUT/predictors_$P/transfusion_ddim100
done

# A nearest-neighbour reference sampler (what a calibrated sampler scores against the constant
# pose on this data; docs/results.md).
$PY scripts/knn_reference.py | tee $OUT/knn_reference.txt

$PY -m prediflow.report $OUT --out $OUT --readme docs/results.md
$PY -m prediflow.report $OUT --out $OUT --no-plot --readme README.md
