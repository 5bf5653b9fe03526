# Sizes that train on a 2-core CPU in minutes (experiment=cpu). Calibrated on hrc_sim: a
# width-128, depth-3 refiner learns the residual within minutes; wider nets learn too slowly per
# minute on 2 cores.
# grid_frac: half the flow refiner's training times at the solver's query time t = 0 (one Euler
# step); with the paper's uniform t the one-step refiner is still adding noise after ~400 steps.
refiner: {latent: 128, depth: 3, n_heads: 4, ff_dim: 256, dropout: 0.0, grid_frac: 0.5}
gcn: {hidden: 128, num_stage: 2, dropout: 0.1}
transfusion: {latent: 128, depth: 3, ff_dim: 256, ddim_steps: 20, max_epochs: 48, lr: 1.0e-3, prediction: eps}
# 48 epochs (1536 steps) so the EMA weights (decay 0.995) forget their random initialisation:
# after 12 epochs 0.995^384 = 15 % of them still was, and HumanMAC's samples were not denoised.
humanmac: {latent: 128, depth: 2, ff_dim: 256, ddim_steps: 20, max_epochs: 48, lr: 1.0e-3, prediction: eps}
swiftdiff: {latent: 128, depth: 3, max_epochs: 8, data_epochs: 48, one_step_epochs: 4, lr: 1.0e-3, two_stage: false}
# VAE epochs are cheap (~15 s each); at 4 the decoder had not learnt the mean motion (its
# prior samples scored 0.29 m mean-sample ADE against 0.16 m for the constant pose).
# vae_samples / dlow_samples: null = the run's samples_per_epoch (8192).
dlow: {nz: 32, hidden: 64, vae_epochs: 40, dlow_epochs: 1, vae_samples: null, dlow_samples: null}
