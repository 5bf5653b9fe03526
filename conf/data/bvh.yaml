# CMU mocap subject 131 (walking, no robot): exercises the pipeline on real motion without an
# interaction stream. Use with robot_cond=false (robot_cond=true is a config error here).
_target_: prediflow.data.datamodule.HRCDataModule
_recursive_: false
name: bvh
source:
  _target_: prediflow.data.readers.bvh.read_bvh
  root: ${oc.env:PREDIFLOW_BVH,../shared/data/cmu_mocap_131_bvh}
  fps: ${..fps}
cache_dir: ${paths.cache_dir}/data
fps: 60.0
obs_seconds: 0.5
pred_seconds: 2.0
n_dct: 20
n_joints: null
robot_links: null
n_keypoints: null
stride_seconds: 0.25
samples_per_epoch: 5000
batch_size: 64
eval_batch_size: 64
num_workers: 0
mm_threshold: 0.2
augment: {p_rotate: 0.5, p_mirror_x: 0.5, p_mirror_y: 0.5}
max_eval_windows: null
seed: ${seed}
