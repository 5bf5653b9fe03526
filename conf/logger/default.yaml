# CSV always; W&B offline (no account, no network). Browse later with `wandb sync <run>/wandb`.
defaults:
  - csv
  - wandb
  - _self_
