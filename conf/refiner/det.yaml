# Deterministic interaction-aware refiner: the same network regressing the residual directly.
name: det
net:
  _target_: prediflow.models.refiners.deterministic.DeterministicRefiner
  latent: ${size.refiner.latent}
  depth: ${size.refiner.depth}
  n_heads: ${size.refiner.n_heads}
  ff_dim: ${size.refiner.ff_dim}
  dropout: ${recipe.refiner.dropout}
