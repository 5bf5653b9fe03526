# @package _global_
# Three seeds of the main comparison; the report aggregates them to mean +- std.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      refiner: flow,det,gcn,none
      robot_cond: true,false
      seed: 0,1,2
