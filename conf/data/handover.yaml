# Real human-human handovers (../shared/data/dynamic_handover_h2h; research-only, never shipped).
# Receiver = predicted human (ZED BODY_34), giver's upper body = the partner stream in the robot
# slot. Recorded at 30 Hz and upsampled to 60 Hz: label results "upsampled".
_target_: prediflow.data.datamodule.HRCDataModule
_recursive_: false
name: handover
source:
  _target_: prediflow.data.readers.handover.read_handover
  root: ${oc.env:PREDIFLOW_HANDOVER,../shared/data/dynamic_handover_h2h}
  fps: ${..fps}
  split_fractions: [0.7, 0.15, 0.15]
  seed: 0
  # Also read the out-of-distribution motion_variation_* files.
  include_variation: false
  # Where those go: mixed (split like the normal ones) or ood (all in the ood split, evaluated
  # with eval.splits=[val,test,ood], never trained on).
  variation_split: mixed
  # Label every frame approach / transfer / retreat (events: per-phase metrics group/<phase>/...);
  # transfer = the frames within phase_window_seconds of the moment the object changes hands
  # (docs/data.md, "Handover phases"). These three keys at these values change no cache key.
  phases: false
  phase_window_seconds: 0.5
cache_dir: ${paths.cache_dir}/data
fps: 60.0
obs_seconds: 0.5
pred_seconds: 2.0
n_dct: 20
n_joints: 34
robot_links: null
n_keypoints: 24
stride_seconds: 0.25
samples_per_epoch: 20000
batch_size: 64
eval_batch_size: 64
num_workers: 0
mm_threshold: 0.2
# No mirroring: a mirror image of a right-handed receiver is a left-handed one (the receivers
# take the object with the right hand, and BODY_34 names keep their side, so a mirrored
# "RIGHT_WRIST" would sit on the left). Rotation about z keeps handedness. Set p_mirror_x /
# p_mirror_y > 0 to mirror anyway (docs/data.md, "Augmentation and handedness").
augment: {p_rotate: 0.5, p_mirror_x: 0.0, p_mirror_y: 0.0}
max_eval_windows: null
seed: ${seed}
