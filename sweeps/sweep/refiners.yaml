# @package _global_
# Tables I and II (refiner rows): every refiner with and without robot conditioning, on the same
# frozen predictor. `python train.py -m sweep=refiners experiment=cpu` is the same as
# `python train.py -m experiment=cpu refiner=flow,det,gcn robot_cond=true,false`; add
# `refiner=flow,det,gcn,none` to also get the predictor-only row from the same protocol.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      refiner: flow,det,gcn
      robot_cond: true,false
