# Offline RL (d3rlpy's IQL) on PickDense-v0 with the camera student's observation (obs_mode cameras,
# the last 8 steps stacked) from the two shipped PickDense-v0 datasets: the oracle's 50 episodes and
# the paper's controller's 25 (its failures too), seeds 5000000 on; evaluated on the 100 validation
# episodes from seed 3000000 (agents/training/offline.py):
# berry offline --config configs/offline/iql_dense_cameras.yaml
datasets:
  - datasets/oracle_dense_cameras-v0
  - datasets/baseline_dense_cameras-v0
history: 8                 # observations the policy sees (0.4 s)
net_arch: [128, 128]       # actor, both critics and the value function
steps: 20000               # gradient steps
steps_per_epoch: 5000
batch_size: 256
learning_rate: 0.0003
gamma: 0.99
expectile: 0.7
weight_temp: 3.0
seed: 1000
eval_seed: 3000000
eval_episodes: 100
eval_workers: 1
out_dir: runs/iql_dense_cameras
