#!/usr/bin/env bash
# Run a fixed set of small, seeded jobs and fingerprint what they produce, so that a refactor can
# show its results are byte-identical for the same seed:
#   scripts/refactor_check.sh /tmp/before      # on the old commit
#   scripts/refactor_check.sh /tmp/after       # on the new one
#   diff /tmp/before/fingerprint.txt /tmp/after/fingerprint.txt   # empty: identical
# The jobs: every refiner with and without the robot (SwiftDiff distilled from TransFusion, 2
# epochs each, tiny data), the other predictors of the zoo, and evaluate.py on one model file.
# One torch thread, so the floating-point reduction order is the same on every run.
set -euo pipefail
OUT=${1:?usage: scripts/refactor_check.sh OUT_DIR}
PY=${PY:-python}
# absolute (the fingerprint step runs from OUT), without resolving a venv's symlink
case $PY in /*) ;; */*) PY=$PWD/$PY ;; *) PY=$(command -v "$PY") ;; esac
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
export OMP_NUM_THREADS=1 WANDB_MODE=offline PREDIFLOW_CACHE="$OUT/cache"
common=(experiment=tiny trainer.max_epochs=2 threads=1)
$PY train.py -m "${common[@]}" refiner=flow,det,gcn,energy,meanflow robot_cond=true,false \
  hydra.sweep.dir="$OUT/train" hydra.sweep.subdir='${hydra.job.num}' > "$OUT/train.log" 2>&1
$PY train.py "${common[@]}" refiner=none hydra.run.dir="$OUT/none" > "$OUT/none.log" 2>&1
$PY pretrain.py -m "${common[@]}" predictor=transfusion,humanmac,dlow,swiftdiff_data \
  hydra.sweep.dir="$OUT/pretrain" hydra.sweep.subdir='${hydra.job.num}' > "$OUT/pretrain.log" 2>&1
$PY evaluate.py ckpt="$OUT/train/0/checkpoints/prediflow.pt" threads=1 \
  hydra.run.dir="$OUT/eval" > "$OUT/eval.log" 2>&1
(cd "$OUT" && $PY "$OLDPWD/scripts/fingerprint.py" train none pretrain eval cache) > "$OUT/fingerprint.txt"
echo "$(wc -l < "$OUT/fingerprint.txt") fingerprints in $OUT/fingerprint.txt"
