algo: ppo
checkpoint_freq: 25000
device: cpu
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
  reward_type: sparse
eval_episodes: 50
eval_freq: 50000
eval_seed: 900000
hyperparams:
  batch_size: 256
  clip_range: 0.2
  ent_coef: 0.0
  gae_lambda: 0.95
  gamma: 0.995
  learning_rate: 0.0003
  n_epochs: 10
  n_steps: 1024
n_envs: 2
out_dir: runs/ppo_dense_privileged_backoff
policy: MlpPolicy
policy_kwargs:
  log_std_init: -2.3
  net_arch:
  - 256
  - 256
residual: true
residual_base: oracle
residual_gate: after_backoff
residual_opening: true
residual_scale: 0.3
seed: 5000
total_timesteps: 250000
value_warmup_steps: 8192
vec_env: subproc
worker_poll_s: 0.002
