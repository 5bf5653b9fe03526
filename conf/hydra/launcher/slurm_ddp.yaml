# SLURM through submitit (pip install -e '.[slurm]'): one node and all its GPUs per job, one task
# (DDP rank) per GPU, for trainer=ddp:
#   python train.py -m hydra/launcher=slurm_ddp trainer=ddp experiment=paper refiner=flow,det,gcn \
#     hydra.launcher.partition=<partition> hydra.launcher.gpus_per_node=8
# srun starts the ranks (Lightning's SLURMEnvironment reads them), so no rank re-executes the
# command; trainer.devices=-1 (every GPU the job sees) then equals tasks_per_node, which
# Lightning checks. Rank 0 writes the model file and metrics.json. Several nodes:
# hydra.launcher.nodes=2 trainer.num_nodes=2.
defaults:
  - submitit_slurm
  - _self_

nodes: 1
gpus_per_node: 4
# One rank per GPU.
tasks_per_node: ${.gpus_per_node}
cpus_per_task: 8
mem_gb: 256
# 24 h. The paper recipe has not been timed on a GPU: a job stopped at the limit continues from
# its checkpoints/last.ckpt when the same command runs again with the same hydra.sweep.dir
# (resume=auto), so give the sweep an explicit hydra.sweep.dir.
timeout_min: 1440
