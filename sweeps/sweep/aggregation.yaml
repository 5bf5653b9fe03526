# @package _global_
# Table III: mean vs. all residual aggregation of one trained PrediFlow model, two protocols of
# the same weights: an evaluation sweep, nothing is retrained (agg is an inference choice).
#   python evaluate.py -m sweep=aggregation ckpt=<run>/checkpoints/prediflow.pt "splits=[test]"
# scripts/reproduce_cpu.sh runs it on the flow refiner with robot conditioning of sweep=refiners.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agg: mean,all
