# SwiftDiff's MLP student trained directly on data (x0 regression from noise, no teacher), the
# comparison row for distillation. It learns the conditional mean, so it needs more epochs than a
# student that copies a teacher (recipe.swiftdiff.data_epochs; measured: docs/results.md, "Moved from config comments").
defaults:
  - swiftdiff
  - _self_

train:
  mode: data
  max_epochs: ${recipe.swiftdiff.data_epochs}
  lr: ${recipe.swiftdiff.data_lr}
  target_bank: null
  # No teacher: judged like the zoo's predictors trained on data (predictor_plateau_stop).
  plateau: ${oc.select:predictor_plateau_stop,null}
