# Group `size`: how big each network is, and nothing else (widths, depths, heads, FFN dims,
# hidden units, latent sizes). How a network is trained or sampled (epochs, learning rates,
# dropout, parameterisation, DDIM steps) is its recipe: conf/recipe/. conf/README.md has the rule.
# Model sizes of the paper and the anchors (docs/design.md §12). The
# predictor and refiner configs interpolate these, so one file sets the scale of every model.
refiner: {latent: 512, depth: 7, n_heads: 8, ff_dim: 1024}
gcn: {hidden: 256, num_stage: 12}
transfusion: {latent: 512, depth: 13, ff_dim: 1024}
humanmac: {latent: 512, depth: 8, ff_dim: 1024}
swiftdiff: {latent: 896, depth: 10}
dlow: {nz: 128, hidden: 128}
