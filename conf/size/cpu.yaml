# Sizes that train on a 2-core CPU in minutes (experiment=cpu). Calibrated on hrc_sim: a
# width-128, depth-3 refiner learns the residual within minutes; wider nets learn too slowly per
# minute on 2 cores.
refiner: {latent: 128, depth: 3, n_heads: 4, ff_dim: 256, dropout: 0.0}
gcn: {hidden: 128, num_stage: 2, dropout: 0.1}
transfusion: {latent: 128, depth: 3, ff_dim: 256, ddim_steps: 20, max_epochs: 24, lr: 1.0e-3}
humanmac: {latent: 128, depth: 2, ff_dim: 256, ddim_steps: 20, max_epochs: 12, lr: 1.0e-3}
swiftdiff: {latent: 128, depth: 3, max_epochs: 8, one_step_epochs: 4, lr: 1.0e-3, two_stage: false}
dlow: {nz: 32, hidden: 64, vae_epochs: 4, dlow_epochs: 2}
