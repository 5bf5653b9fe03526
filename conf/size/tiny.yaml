# Group `size`: how big each network is, and nothing else (conf/README.md).
# Smallest sizes, for tests (seconds).
refiner: {latent: 32, depth: 1, n_heads: 2, ff_dim: 32}
gcn: {hidden: 16, num_stage: 1}
transfusion: {latent: 32, depth: 1, ff_dim: 32}
humanmac: {latent: 32, depth: 2, ff_dim: 32}
swiftdiff: {latent: 32, depth: 1}
dlow: {nz: 8, hidden: 16}
