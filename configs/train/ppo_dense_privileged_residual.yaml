# PPO residual policy on top of the privileged oracle, PickDense-v0 (agents/inference/residual.py,
# residual_base: oracle): the oracle picks; the policy, which sees the privileged state, the
# oracle's flags and its proposed action, learns corrections to the mount's motion. Its 15
# checkpoints pick 86-95 % of the validation episodes where the oracle picks 92 %, the best of them
# 86.0 % of the bench's PickDense episodes against the oracle's 88.0 %: no more than random
# corrections of its size move the oracle's rate (docs/experiments.md), so it is not shipped:
# berry train --config configs/train/ppo_dense_privileged_residual.yaml
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
n_envs: 2                 # one worker per core of the 2-core machine
vec_env: subproc
seed: 5000                # training envs: seeds 5000, 5001 (each continues its own RNG)
eval_seed: 900000         # held-out evaluation seeds (berry bench uses 2_000_000 and up)
eval_episodes: 50
eval_freq: 20000          # env steps between evaluations
checkpoint_freq: 20000
total_timesteps: 300000
residual: true
residual_base: oracle
residual_scale: 0.2       # correction at most 0.2 x search speed (20 mm/s; 4 mm of aim at the oracle's gain of 5 /s)
value_warmup_steps: 20480 # 10 rollouts with the policy fixed while the value network learns the oracle's returns
policy: MlpPolicy
policy_kwargs:
  net_arch: [256, 256]
  log_std_init: -3.0      # exploration std 0.05, 1 mm/s: below the oracle's 10 mm/s "settled" speed
hyperparams:
  n_steps: 1024           # per env
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0001
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
out_dir: runs/ppo_dense_privileged_residual
