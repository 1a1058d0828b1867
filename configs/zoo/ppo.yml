# rl-zoo3 hyperparameters for berry_env (python -m rl_zoo3.train --algo ppo --env <id>
#   --gym-packages berry_env -conf configs/zoo/ppo.yml).  Plain PPO on the default observation.
berry_env/PickIsolated-v0: &pick
  n_envs: 2
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
  monitor_kwargs: "dict(info_keywords=('is_success',))"

berry_env/PickCluster-v0:
  <<: *pick

berry_env/PickDense-v0:
  <<: *pick
  n_timesteps: !!float 3e6
