# @package _global_
# Beyond the paper: Euler steps of the flow refiner (1 = the paper). One step from t=0 regresses
# the conditional mean; more steps keep the residuals stochastic (docs/method.md).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      refiner: flow
      agg: mean,all
      refiner.net.n_steps: 1,4,16
