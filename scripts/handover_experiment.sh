#!/usr/bin/env bash
# The handover experiment (issue #16) end to end on a CPU: experiment=handover_cpu on the real
# human-human handovers (research-only: ../shared/data/dynamic_handover_h2h, or the folder in
# $PREDIFLOW_HANDOVER; docs/data.md). Steps, each logged to $OUT/logs/<step>.log:
#   none0      the predictor-only run (refiner=none) at seed 0; it trains the frozen predictor
#              and caches it under .cache/prediflow/predictors, the seed-0 refiner runs read it
#   refiners0  the six refiner runs of sweeps/sweep/handover.yaml at seed 0 (refiner=flow,det,gcn
#              x robot_cond=true,false), evaluated on val, test and ood
#   none1, refiners1  the same at seed 1, with a predictor trained from seed 1 (predictor.seed=1)
#   report     python -m prediflow.report on $OUT/sweep: test tables in $OUT/report, val and ood
#              tables in $OUT/report/val and $OUT/report/ood
# Resumable: rerun the script after a kill. A finished step (its logs/<step>.done) is skipped; the
# step that was killed runs again, where each train.py job resumes its own last.ckpt, or only
# re-evaluates when its model file is complete (a finished job of that step is evaluated again).
#   scripts/handover_experiment.sh
#   OUT=multirun/handover_gpu OVERRIDES="trainer=gpu" scripts/handover_experiment.sh
#   SEEDS=1 scripts/handover_experiment.sh   # only the seed-1 steps (e.g. on a second machine)
#   OVERRIDES="threads=1 hydra/launcher=joblib hydra.launcher.n_jobs=2" scripts/handover_experiment.sh
#                                             # two jobs of each sweep at a time (docs/sweeps.md)
# OVERRIDES: extra Hydra overrides for every train.py job (space-separated, no spaces inside).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
OUT=${OUT:-multirun/handover}
read -r -a EXTRA <<< "${OVERRIDES:-}"
export WANDB_MODE=${WANDB_MODE:-offline}
DATA=${PREDIFLOW_HANDOVER:-../shared/data/dynamic_handover_h2h}
if [[ ! -d $DATA ]]; then
  echo "handover data not found at $DATA (research-only, not shipped: docs/data.md);" \
    "set PREDIFLOW_HANDOVER=<folder>" >&2
  exit 2
fi
mkdir -p "$OUT/logs"

# step NAME COMMAND...: run COMMAND into logs/NAME.log unless logs/NAME.done says it finished.
step() {
  local name=$1
  shift
  if [[ -e $OUT/logs/$name.done ]]; then
    echo "$(date +%T) skip $name (finished before)"
    return
  fi
  echo "$(date +%T) run  $name (log: $OUT/logs/$name.log)"
  if ! "$@" > "$OUT/logs/$name.log" 2>&1; then
    tail -n 20 "$OUT/logs/$name.log" >&2
    echo "$(date +%T) FAILED $name: $OUT/logs/$name.log; rerun the script to resume" >&2
    exit 1
  fi
  touch "$OUT/logs/$name.done"
}

# Per seed: the predictor-only row (refiner=none, a sweep of its own: sweeps/sweep/handover.yaml
# says why), then the named sweep, called by name (a command-line seed= replaces the sweep's).
# Seed 0 uses the default cached predictor (trained from seed 0); every other seed trains its
# own predictor (predictor.seed=SEED, cached under that seed), so the seeds vary the predictor
# as well as the refiners. Job folders are named by what the step varies, whatever OVERRIDES adds.
for SEED in ${SEEDS:-0 1}; do
  PSEED=()
  [[ $SEED != 0 ]] && PSEED=("predictor.seed=$SEED")
  step none$SEED $PY train.py -m experiment=handover_cpu refiner=none seed=$SEED "${PSEED[@]}" \
    "${EXTRA[@]}" hydra.sweep.dir="$OUT/sweep/none" "hydra.sweep.subdir=seed$SEED"
  step refiners$SEED $PY train.py -m sweep=handover experiment=handover_cpu seed=$SEED \
    "${PSEED[@]}" "${EXTRA[@]}" hydra.sweep.dir="$OUT/sweep/seed$SEED" \
    'hydra.sweep.subdir=${refiner.name}_robot_cond_${robot_cond}'
done
# Always rebuilt (seconds): Table I is PrediFlow (flow, robot_cond=true) against the predictor.
$PY -m prediflow.report "$OUT/sweep" --out "$OUT/report" > "$OUT/logs/report.log" 2>&1
for SPLIT in val ood; do
  $PY -m prediflow.report "$OUT/sweep" --split $SPLIT --no-plot --out "$OUT/report/$SPLIT" \
    > "$OUT/logs/report_$SPLIT.log" 2>&1
done
echo "$(date +%T) done: tables in $OUT/report/tables.md, $OUT/report/val, $OUT/report/ood"
