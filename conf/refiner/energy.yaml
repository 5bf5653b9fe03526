# Energy-score refiner (issue #15, second candidate): PrediFlow's interaction-aware
# SE-Transformer without a time input maps source noise to a residual in one forward pass,
# trained with the fair energy score (strictly proper: Gneiting & Raftery 2007) of n_draws
# draws per window, so its M residuals keep the residual's spread. robot_cond=false drops the
# robot AdaLN.
name: energy
net:
  _target_: prediflow.models.refiners.energy.EnergyRefiner
  latent: ${size.refiner.latent}
  depth: ${size.refiner.depth}
  n_heads: ${size.refiner.n_heads}
  ff_dim: ${size.refiner.ff_dim}
  dropout: ${recipe.refiner.dropout}
  # Draws per training window in the loss (>= 2); each costs one forward/backward pass.
  n_draws: 4
