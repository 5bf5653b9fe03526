# A few short simulated trials, for tests and smoke runs (seconds to generate).
defaults:
  - hrc_sim
  - _self_
name: hrc_sim_tiny
source:
  # Large enough for the interaction probe's overall margin (tests/data/test_sim.py).
  n_trials: 10
  trial_seconds: 60.0
  split: [8, 1, 1]
  n_subjects: 3
samples_per_epoch: 256
batch_size: 32
max_eval_windows: 32
