# @package _global_
# The CPU real-time preset (issue #17): the CPU recipe (experiment=cpu) deployed at the N x M that
# keeps one observation -> its predictions under 16.7 ms (60 Hz) p50 on 2 cores. The model file
# records deploy.n / deploy.m, which PrediFlow.predict() and StreamingPredictor use when given
# none; the evaluation scores the model at that N x M (metrics.json), so its accuracy cost
# against experiment=cpu's 50 x 10 is read off the two runs (docs/performance.md).
#   python train.py experiment=realtime_cpu
defaults:
  - cpu
  - _self_

# 10 x 1: the N x M measured inside the budget on the development machine of stop 13 (2 cores
# with AMX: p50 7.8 ms, 60 Hz stream p50 11.6 ms; 50 x 10 took 119 ms). docs/performance.md has
# the figures, and the machine of stop 14 (no AMX) on which it did not fit.
eval:
  n: 10
  m: 1
