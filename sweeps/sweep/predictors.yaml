# @package _global_
# Table II (predictor rows): `python pretrain.py -m sweep=predictors experiment=cpu`.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      predictor: transfusion,humanmac,dlow,swiftdiff
