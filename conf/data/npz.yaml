# Your own HRC recordings in the Trial format (docs/data.md): a folder with manifest.json
# and one .npz per trial. Set data.source.root and the dimensions of your skeleton/robot.
_target_: prediflow.data.datamodule.HRCDataModule
_recursive_: false
name: npz
source:
  _target_: prediflow.data.readers.npz.read_npz
  root: ???
cache_dir: null
fps: 60.0
obs_seconds: 0.5
pred_seconds: 2.0
n_dct: 20
n_joints: null
robot_links: null
n_keypoints: null
stride_seconds: 0.5
samples_per_epoch: 50000
batch_size: 64
eval_batch_size: 64
num_workers: 0
mm_threshold: 0.2
augment: {p_rotate: 0.5, p_mirror_x: 0.5, p_mirror_y: 0.5}
max_eval_windows: null
seed: ${seed}
