algo: ppo
batch_size: 512
beta0: 0.5
beta_decay: 0.5
close_margin: 0.0
close_margin_steps: all
closing_head: false
cut_weight: 10
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
episodes_per_round: 200
epochs: 50
eval_episodes: 50
eval_seed: 900000
eval_workers: 2
fit_student: true
handover: paper_bottom_view
history: 8
learning_rate: 0.001
net_arch:
- 256
- 256
out_dir: runs/dagger_realistic_suite
randomise: suite
residual: false
rounds: 8
seed: 11000
standardise: true
student_init: agents/policies/starts/student_dense_cameras_ideal.zip
student_of: oracle
teacher: oracle
teacher_noise: 0.0
teacher_options:
  cut_tolerance: 0.004
  hold_tolerance: 0.01
  target_from: cameras
train_env_ids:
- berry_env/PickDense-v0
- berry_env/PickIsolated-v0
- berry_env/PickDense-v0
- berry_env/PickCluster-v0
