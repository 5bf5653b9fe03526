# Group `size`: how big each network is, and nothing else (conf/README.md).
# Sizes that train on a 2-core CPU in minutes (experiment=cpu; why these widths:
# docs/results.md, "Moved from config comments").
refiner: {latent: 128, depth: 3, n_heads: 4, ff_dim: 256}
gcn: {hidden: 128, num_stage: 2}
transfusion: {latent: 128, depth: 3, ff_dim: 256}
humanmac: {latent: 128, depth: 2, ff_dim: 256}
swiftdiff: {latent: 128, depth: 3}
dlow: {nz: 32, hidden: 64}
