# SwiftDiff's MLP student trained directly on data (x0 regression from noise, no teacher), the
# comparison row for distillation. It learns the conditional mean, so it needs more epochs than a
# student that copies a teacher: on hrc_sim at experiment=cpu, 8 epochs gave a test median ADE of
# 0.184 m and 48 epochs 0.172 m (its val loss kept falling until ~50 epochs).
defaults:
  - swiftdiff
  - _self_

train:
  mode: data
  max_epochs: ${recipe.swiftdiff.data_epochs}
  lr: ${recipe.swiftdiff.data_lr}
  target_bank: null
