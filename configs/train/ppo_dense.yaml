# Plain PPO (no controller underneath) on PickDense-v0, default observations.
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs: {}
n_envs: 2
vec_env: subproc
seed: 1000
eval_seed: 900000
eval_episodes: 20
eval_freq: 20000
checkpoint_freq: 50000
total_timesteps: 1000000
residual: false
policy: MlpPolicy
policy_kwargs:
  net_arch: [128, 128]
hyperparams:
  n_steps: 1024
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.99
  ent_coef: 0.0
out_dir: runs/ppo_dense
