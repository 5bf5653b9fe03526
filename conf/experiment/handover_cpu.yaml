# @package _global_
# The CPU recipe (experiment=cpu: size, recipe and trainer cpu, plateau stops, N=50 M=10) on the
# real human-human handovers (issue #16; research-only data, docs/data.md): the giver's upper
# body is the partner stream in the robot slot, the motion_variation_* files are the ood split
# (never trained on), and the handover phases label the windows (per-phase group/<phase>/...
# metrics). The whole experiment, resumable: scripts/handover_experiment.sh. One run:
#   python train.py experiment=handover_cpu refiner=flow robot_cond=true
defaults:
  - cpu
  - override /data: handover
  - _self_

data:
  source:
    include_variation: true
    variation_split: ood
    phases: true
    phase_window_seconds: 0.5
  # experiment=cpu's loader, kept so the two recipes differ by their data only: 256 windows per
  # step, and 8192 per epoch, about one pass over the distinct window starts of the 105
  # training recordings at 60 Hz (their count: docs/data.md, "Handover phases"), so an epoch
  # (and plateau_stop's window over epochs) spans the training set as it does on hrc_sim.
  samples_per_epoch: 8192
  batch_size: 256
  eval_batch_size: 64
  # At most 160 windows per split, experiment=cpu's, so no split evaluates longer than there:
  # val and test are scored whole, ood on 160 evenly spaced windows of its 30 recordings.
  max_eval_windows: 160
  # No augmentation, as experiment=cpu: the scene is fixed in the recording's world frame (the
  # giver stands at the origin, every receiver walks the same way past), and rotated windows
  # show layouts no test or ood window has.
  augment: {p_rotate: 0.0, p_mirror_x: 0.0, p_mirror_y: 0.0}

eval:
  splits: [val, test, ood]
