# PPO residual policy on top of the privileged oracle, PickDense-v0, acting only where the oracle's
# strategy runs out: from its first back-off of an episode (agents/inference/residual.py,
# residual_gate: after_backoff), on the mount's motion and the opening. The oracle acts alone
# until then, so an episode without a back-off is the oracle's to the bit; the training and
# evaluation episodes are those that back off. Its final model is shipped as
# agents/policies/ppo_dense_privileged_backoff.zip: 919 of 1,000 validation episodes (seeds
# 3,000,000+) where the oracle picks 909, 90.5 % of the bench's PickDense episodes where the oracle picks 88.0 %
# (docs/experiments.md):
# berry train --config configs/train/ppo_dense_privileged_backoff.yaml
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
  reward_type: sparse      # 1 on a damage-free pick, else 0: nothing to earn by holding the target in the ring
n_envs: 2                 # one worker per core of the 2-core machine
vec_env: subproc
seed: 5000                # training envs: seeds 5000, 5001 (each continues its own RNG)
eval_seed: 900000         # held-out evaluation seeds (berry bench uses 2_000_000 and up)
eval_episodes: 50         # the first 50 episodes from seed 900,000 on that back off
eval_freq: 50000          # env steps (the agent's) between evaluations
checkpoint_freq: 25000
total_timesteps: 250000
residual: true
residual_base: oracle
residual_gate: after_backoff
residual_opening: true
residual_scale: 0.3       # correction at most 0.3 x search speed (30 mm/s) and 0.3 of the servo range (about 6 mm of opening radius)
value_warmup_steps: 8192  # 4 rollouts with the policy fixed while the value network learns the oracle's returns
policy: MlpPolicy
policy_kwargs:
  net_arch: [256, 256]
  log_std_init: -2.3      # exploration std 0.1: 3 mm/s per axis (below the oracle's 10 mm/s "settled" speed), 0.6 mm of opening radius
hyperparams:
  n_steps: 1024           # per env
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.995            # a back-off episode's agent part lasts a median of 127 steps
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
out_dir: runs/ppo_dense_privileged_backoff
