algo: ppo
checkpoint_freq: 50000
device: cpu
env_id: berry_env/PickDense-v0
env_kwargs: {}
eval_episodes: 20
eval_freq: 20000
eval_seed: 900000
hyperparams:
  batch_size: 256
  clip_range: 0.2
  ent_coef: 0.0
  gae_lambda: 0.95
  gamma: 0.99
  learning_rate: 0.0003
  n_epochs: 10
  n_steps: 1024
n_envs: 2
out_dir: runs/dense_v4
policy: MlpPolicy
policy_kwargs:
  log_std_init: -1.5
  net_arch:
  - 128
  - 128
residual: true
residual_scale: 0.3
seed: 1000
total_timesteps: 300000
vec_env: subproc
