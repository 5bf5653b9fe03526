# MeanFlow refiner (Geng et al. 2025, arXiv 2505.13447; issue #15): PrediFlow's network with a
# second time input r, trained on the average velocity u(Y_t, r, t) by the MeanFlow identity
# (one JVP per step). One step Y_1 = Y_0 + u(Y_0, r=1, t=0) samples the residual instead of
# returning its conditional mean (docs/method.md). robot_cond=false drops the robot AdaLN.
name: meanflow
net:
  _target_: prediflow.models.refiners.meanflow.MeanFlowRefiner
  latent: ${size.refiner.latent}
  depth: ${size.refiner.depth}
  n_heads: ${size.refiner.n_heads}
  ff_dim: ${size.refiner.ff_dim}
  dropout: ${recipe.refiner.dropout}
  # Sampling intervals from t=0 (noise) to 1 (data); 1 = one network evaluation.
  n_steps: 1
  t_scale: 1000.0
  # Share of training pairs with r = t (plain flow matching of the instantaneous velocity); the
  # rest have t < r and train the average velocity. The paper's default is 0.75.
  equal_frac: 0.75
  # Share of training pairs with the whole interval (t, r) = (0, 1), the one-step sampler's own
  # (0: the paper's sampling; at most 1 - equal_frac). With init_refiner=<a flow run's model
  # file> it is the short-budget recipe of docs/results.md ("MeanFlow from a flow refiner").
  boundary_frac: 0.0
  # The JVP's tangent: conditional (x1 - x0, the paper's) or model (the network's own
  # instantaneous velocity, the improved MeanFlow's, arXiv 2512.02012).
  tangent: conditional
  # Training times: logit_normal (sigmoid of N(time_mu, time_sigma^2)) or uniform. time_mu is in
  # prediflow's time (t = 1 data): the paper's lognorm(-0.4, 1.0) (its t = 1 is noise) is 0.4.
  time_dist: logit_normal
  time_mu: 0.4
  time_sigma: 1.0
  # Adaptive loss weight sg(1 / (||err||^2 + c)^p); p = 1 is the paper's default (0 = plain MSE,
  # 0.5 = Pseudo-Huber).
  adaptive_p: 1.0
  adaptive_c: 1.0e-3
