# Model sizes and training lengths of the paper and the anchors (ANCHORS.md). The predictor and
# refiner configs interpolate these, so one file sets the scale of every model.
refiner: {latent: 512, depth: 7, n_heads: 8, ff_dim: 1024, dropout: 0.2}
gcn: {hidden: 256, num_stage: 12, dropout: 0.5}
transfusion: {latent: 512, depth: 13, ff_dim: 1024, ddim_steps: 100, max_epochs: 3000, lr: 3.0e-4, prediction: eps}
humanmac: {latent: 512, depth: 8, ff_dim: 1024, ddim_steps: 100, max_epochs: 1000, lr: 3.0e-4, prediction: eps}
swiftdiff: {latent: 896, depth: 10, max_epochs: 500, data_epochs: 500, one_step_epochs: 500, lr: 3.0e-4, two_stage: true}
# DLow: the anchor's epochs of 5000 (VAE) and 1000 (mapping) windows, not the run's 50000.
dlow: {nz: 128, hidden: 128, vae_epochs: 500, dlow_epochs: 500, vae_samples: 5000, dlow_samples: 1000}
