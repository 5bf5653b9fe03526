# Multi-GPU data parallel through Lightning (metrics are sum/count states, so they do not
# depend on the number of devices). On SLURM, combine with hydra/launcher=submitit_slurm.
defaults:
  - default
  - _self_
accelerator: gpu
devices: -1
strategy: ddp
sync_batchnorm: true
precision: bf16-mixed
