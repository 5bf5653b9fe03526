# @package _global_
# The handover experiment (issue #16): every refiner with and without the partner (the giver's
# upper body) as the condition, two seeds, on the same frozen predictor. Run it with its
# experiment:
#   python train.py -m sweep=handover experiment=handover_cpu
# (= python train.py -m experiment=handover_cpu refiner=flow,det,gcn robot_cond=true,false
# seed=0,1). The predictor-only rows are a sweep of their own, because a grid that also
# swept refiner=none would run it twice per seed (robot_cond=true and false are one run for it):
#   python train.py -m experiment=handover_cpu refiner=none seed=0,1
# scripts/handover_experiment.sh runs both, resumably, and the report.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      refiner: flow,det,gcn
      robot_cond: true,false
      seed: 0,1
