# PrediFlow's refiner: residual flow matching with the interaction-aware SE-Transformer
# (paper §III-B/C: 7 layers, latent 512). robot_cond=false gives the "Stochastic Refiner".
name: flow
net:
  _target_: prediflow.models.refiners.flow.FlowRefiner
  latent: ${size.refiner.latent}
  depth: ${size.refiner.depth}
  n_heads: ${size.refiner.n_heads}
  ff_dim: ${size.refiner.ff_dim}
  dropout: ${recipe.refiner.dropout}
  # Integration from t=0 to 1; the paper uses one Euler step. More steps keep the M residuals
  # stochastic (one step from t=0 converges to the conditional mean, docs/method.md).
  n_steps: 1
  solver: euler
  t_scale: 1000.0
  # velocity (the paper: the net outputs u) or data (the net outputs x_1, u = (x_1 - Y_t)/(1 - t)).
  param: velocity
  # Share of training times drawn from the solver's query times (one Euler step: t = 0) instead
  # of U[0, 1). 0 = the paper's uniform sampling (recipe=paper); the CPU recipe uses 0.5, because
  # one-step inference only queries t = 0 (docs/method.md).
  grid_frac: ${recipe.refiner.grid_frac}
