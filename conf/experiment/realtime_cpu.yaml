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

# 10 x 1: the N x M measured inside the budget on the development machine of stop 13; the
# figures are in docs/performance.md and docs/results.md, "Moved from config comments".
eval:
  n: 10
  m: 1
