# The embedded default dataset: a simulated HRC desktop-disassembly study with a UR5e
# (docs/hrc_sim.md). Generated on first use and cached under paths.cache_dir; no download.
_target_: prediflow.data.datamodule.HRCDataModule
_recursive_: false
name: hrc_sim
source:
  _target_: prediflow.data.sim.simulate_study
  n_trials: 32
  trial_seconds: 280.0
  fps: ${..fps}
  split: [24, 4, 4]
  n_subjects: 8
  seed: 0
  noise_std: 0.003
cache_dir: ${paths.cache_dir}/data
fps: 60.0
obs_seconds: 0.5
pred_seconds: 2.0
n_dct: 20
n_joints: 24
n_keypoints: 8
# Robot link segments between keypoints for the penetration rate: "chain" joins consecutive
# keypoints (base -> ... -> tool tip), or give a list of index pairs.
robot_links: chain
stride_seconds: 0.5
samples_per_epoch: 50000
batch_size: 64
eval_batch_size: 64
num_workers: 0
mm_threshold: 0.2
augment: {p_rotate: 0.5, p_mirror_x: 0.5, p_mirror_y: 0.5}
max_eval_windows: null
seed: ${seed}
