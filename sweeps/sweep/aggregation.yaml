# @package _global_
# Table III: mean vs. all residual aggregation for PrediFlow (same training, two protocols).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      refiner: flow
      robot_cond: "true"
      agg: mean,all
