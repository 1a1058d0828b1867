algo: iql
batch_size: 256
d3rlpy_version: 2.8.0
datasets:
- datasets/oracle_dense_cameras-v0
- datasets/baseline_dense_cameras-v0
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
eval_episodes: 100
eval_seed: 3000000
eval_workers: 1
expectile: 0.7
gamma: 0.99
history: 8
learning_rate: 0.0003
net_arch:
- 128
- 128
out_dir: runs/iql_dense_cameras
seed: 1000
steps: 20000
steps_per_epoch: 5000
weight_temp: 3.0
