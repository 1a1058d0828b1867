# TQC residual policy on top of the privileged oracle, PickDense-v0, on the sparse reward: the
# configuration of tqc_dense_privileged_residual.yaml, whose dense-reward run learned to hold the
# target in the ring until the time limit (docs/experiments.md, "Privileged TQC, a residual on the oracle"):
# berry train --config configs/train/tqc_dense_privileged_residual_sparse.yaml
algo: tqc
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
  reward_type: sparse      # 1 on a damage-free pick, else 0: nothing to earn by holding the target in the ring
n_envs: 2                 # one worker per core of the 2-core machine
vec_env: subproc
seed: 5000                # training envs: seeds 5000, 5001 (each continues its own RNG)
eval_seed: 900000         # held-out evaluation seeds (berry bench uses 2_000_000 and up)
eval_episodes: 50
eval_freq: 20000          # env steps between evaluations
checkpoint_freq: 40000    # each with its replay buffer
total_timesteps: 200000
residual: true
residual_base: oracle
residual_scale: 0.2       # correction at most 0.2 x search speed (20 mm/s), as the PPO residual on the oracle
policy: MlpPolicy
policy_kwargs:
  net_arch: [256, 256]
  log_std_init: -3.0      # SB3's default for SAC/TQC: small corrections once learning starts
hyperparams:
  learning_rate: 0.0003
  buffer_size: 200000     # the whole run
  learning_starts: 5000   # env steps of uniform random corrections before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 2           # one update every second vector step (4 env steps): 2 cores
  gradient_steps: 1
  ent_coef: auto          # target entropy -3: about 0.09 of the correction range per axis (1.8 mm/s)
  top_quantiles_to_drop_per_net: 2
out_dir: runs/tqc_dense_privileged_residual_sparse
