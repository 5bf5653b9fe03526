# Group `size`: size=cpu with a latent-384 predictor (TransFusion teacher 384 / FFN 768, SwiftDiff
# student 384); the refiners, HumanMAC and DLow as in size=cpu. With experiment=cpu it meets #14's
# predictor criteria on hrc_sim at several CPU-hours, far over make run's budget
# (docs/results.md, "Stop 22"). Use: python train.py experiment=cpu size=cpu_wide
defaults:
  - cpu
  - _self_

transfusion: {latent: 384, depth: 3, ff_dim: 768}
swiftdiff: {latent: 384, depth: 3}
