# @package _global_
# All hyper-parameters of the paper (§IV-A): 1000 epochs x 50,000 windows, batch 64, lr 2.5e-4,
# 100 warm-up epochs then cosine annealing, 7-layer latent-512 refiner, N = 50, M = 10,
# evaluation on every test window. Meant for a GPU node (trainer=gpu or ddp).
defaults:
  - override /size: paper
  - override /recipe: paper

data:
  samples_per_epoch: 50000
  batch_size: 64
  max_eval_windows: null

trainer:
  max_epochs: 1000

optim:
  lr: 2.5e-4
  warmup_frac: 0.1
  ema_decay: null

eval:
  n: 50
  m: 10
