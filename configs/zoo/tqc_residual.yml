# rl-zoo3 hyperparameters for a TQC (sb3-contrib) residual policy on top of the paper's controller,
# as configs/train/tqc_dense_residual.yaml trains it with `berry train`:
#   python -m rl_zoo3.train --algo tqc --env berry_env/PickDense-v0 --gym-packages berry_env \
#     -conf configs/zoo/tqc_residual.yml
# The env is wrapped in agents.residual.ResidualWrapper (corrections of at most 0.3 x the search
# speed to the controller's motion), so `agents` must be importable (the package's own install).
berry_env/PickDense-v0: &pick
  env_wrapper:
    - agents.residual.ResidualWrapper:
        scale: 0.3
  n_envs: 2
  n_timesteps: !!float 1.2e5
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 2
  gradient_steps: 1
  ent_coef: 'auto'
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-3)"
  monitor_kwargs: "dict(info_keywords=('is_success',))"

berry_env/PickCluster-v0:
  <<: *pick

berry_env/PickIsolated-v0:
  <<: *pick
