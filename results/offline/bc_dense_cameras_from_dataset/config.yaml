algo: ppo
batch_size: 512
beta0: 1.0
beta_decay: 0.5
close_margin: 0.0
close_margin_steps: all
closing_head: false
cut_weight: 10
dataset: datasets/oracle_dense_cameras-v0
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
episodes_per_round: 50
epochs: 300
eval_episodes: 50
eval_seed: 900000
eval_workers: 1
fit_student: true
handover: none
history: 8
learning_rate: 0.001
net_arch:
- 256
- 256
out_dir: runs/bc_dense_cameras_from_dataset
randomise: none
residual: false
rounds: 1
seed: 1000
standardise: true
student_init: null
student_of: oracle
teacher: oracle
teacher_noise: 0.0
teacher_options: {}
train_env_ids:
- berry_env/PickDense-v0
