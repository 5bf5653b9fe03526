# Data parallel over all GPUs of a node through Lightning's DDP: one process (rank) per device,
# each on its share of every batch, gradients averaged. data.batch_size is per rank: the global
# batch is devices x data.batch_size. The metrics are sum/count states, so they do not depend on
# the number of devices.
#   python train.py trainer=ddp                                    # every GPU of this node
#   python train.py trainer=ddp trainer.accelerator=cpu trainer.devices=2   # 2 CPU processes (gloo)
#   python train.py -m hydra/launcher=slurm_ddp trainer=ddp ...    # SLURM: one task per GPU
# Rank 0 alone writes checkpoints/prediflow.pt and metrics.json and runs the final evaluation; a
# predictor missing from the cache is trained once, by rank 0 in one process, before the DDP fit
# (prediflow/lit/distributed.py). A local multirun (-m with the basic launcher) is refused:
# Lightning re-executes the command in each rank.
defaults:
  - default
  - _self_
accelerator: gpu
devices: -1
strategy: ddp
# null = by accelerator: bf16-mixed and SyncBatchNorm on GPUs; 32-true and plain BatchNorm on
# CPUs (torch's SyncBatchNorm runs on CUDA only, and bf16 autocast on a CPU is slower than fp32).
# Set a value to override either.
precision: null
sync_batchnorm: null
