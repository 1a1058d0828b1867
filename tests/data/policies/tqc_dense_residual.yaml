algo: tqc
checkpoint_freq: 50000
device: cpu
env_id: berry_env/PickDense-v0
env_kwargs: {}
eval_episodes: 20
eval_freq: 20000
eval_seed: 900000
hyperparams:
  batch_size: 256
  buffer_size: 200000
  ent_coef: auto
  gamma: 0.99
  gradient_steps: 1
  learning_rate: 0.0003
  learning_starts: 5000
  tau: 0.005
  top_quantiles_to_drop_per_net: 2
  train_freq: 2
n_envs: 2
out_dir: runs/tqc_dense_residual
policy: MlpPolicy
policy_kwargs:
  log_std_init: -3.0
  net_arch:
  - 256
  - 256
residual: true
residual_scale: 0.3
seed: 1000
total_timesteps: 120000
vec_env: subproc
worker_poll_s: 0.002
