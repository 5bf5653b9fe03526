# Smallest sizes, for tests (seconds).
refiner: {latent: 32, depth: 1, n_heads: 2, ff_dim: 32, dropout: 0.0}
gcn: {hidden: 16, num_stage: 1, dropout: 0.0}
transfusion: {latent: 32, depth: 1, ff_dim: 32, ddim_steps: 5, max_epochs: 1, lr: 1.0e-3, prediction: eps}
humanmac: {latent: 32, depth: 2, ff_dim: 32, ddim_steps: 5, max_epochs: 1, lr: 1.0e-3, prediction: eps}
swiftdiff: {latent: 32, depth: 1, max_epochs: 1, data_epochs: 1, one_step_epochs: 1, lr: 1.0e-3, two_stage: true}
dlow: {nz: 8, hidden: 16, vae_epochs: 1, dlow_epochs: 1, vae_samples: null, dlow_samples: null}
