# @package _global_
# Table II (predictor rows): `python pretrain.py -m sweep=predictors experiment=cpu`: the four
# predictors and SwiftDiff's student trained directly on data (the comparison for distillation).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      predictor: transfusion,humanmac,dlow,swiftdiff,swiftdiff_data
