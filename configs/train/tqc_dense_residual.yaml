# TQC (sb3-contrib) residual policy on top of the paper's controller, PickDense-v0 (agents/inference/residual.py):
# the off-policy counterpart of ppo_dense_residual.yaml, same env, seeds and residual.
algo: tqc
env_id: berry_env/PickDense-v0
env_kwargs: {}
n_envs: 2                 # one worker per core of the 2-core machine
vec_env: subproc
seed: 1000                # training envs: seeds 1000, 1001 (each continues its own RNG)
eval_seed: 900000         # held-out evaluation seeds (berry bench uses 2_000_000 and up)
eval_episodes: 20
eval_freq: 20000          # env steps between evaluations
checkpoint_freq: 50000
total_timesteps: 120000
residual: true
residual_scale: 0.3       # correction at most 0.3 x search speed (30 mm/s)
policy: MlpPolicy
policy_kwargs:
  net_arch: [256, 256]
  log_std_init: -3.0      # SB3's default for SAC/TQC: small corrections once learning starts
hyperparams:
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 5000   # env steps of uniform random corrections before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 2           # one update every second vector step (4 env steps): 2 cores
  gradient_steps: 1
  ent_coef: auto
  top_quantiles_to_drop_per_net: 2
out_dir: runs/tqc_dense_residual
