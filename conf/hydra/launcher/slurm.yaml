# SLURM through submitit (pip install -e '.[slurm]'): one GPU per job, every job of a sweep its
# own SLURM job, for trainer=gpu:
#   python train.py -m hydra/launcher=slurm trainer=gpu experiment=paper refiner=flow,det,gcn \
#     robot_cond=true,false hydra.launcher.partition=<partition>
# For several GPUs per job (DDP) see slurm_ddp.yaml. Every key of the plugin's submitit_slurm
# (partition, account, qos, constraint, additional_parameters, ...) can be set on the command line.
defaults:
  - submitit_slurm
  - _self_

nodes: 1
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 64
# 24 h. The paper recipe has not been timed on a GPU: a job stopped at the limit continues from
# its checkpoints/last.ckpt when the same command runs again with the same hydra.sweep.dir
# (resume=auto), so give the sweep an explicit hydra.sweep.dir.
timeout_min: 1440
