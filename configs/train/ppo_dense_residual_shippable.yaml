# PPO residual policy on top of the paper's controller, PickDense-v0 (agents/inference/residual.py),
# trained for shippable picks: ppo_dense_residual.yaml with the reward's stem term on
# (stem_weight: 10, as much as a success earns), so the EvalCallback's best by mean return counts
# the stem too.
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  stem_weight: 10.0       # -10 x min(|stem error| / 5 mm, 1) on the cut: the stem outside its spec
n_envs: 2                 # one worker per core of the 2-core machine
vec_env: subproc
seed: 1000                # training envs: seeds 1000, 1001 (each continues its own RNG)
eval_seed: 900000         # held-out evaluation seeds (berry bench uses 2_000_000 and up)
eval_episodes: 20
eval_freq: 20000          # env steps between evaluations
checkpoint_freq: 50000
total_timesteps: 300000
residual: true
residual_scale: 0.3       # correction at most 0.3 x search speed (30 mm/s)
policy: MlpPolicy
policy_kwargs:
  net_arch: [128, 128]
  log_std_init: -1.5      # small corrections at first (std 0.22): start near the paper's controller
hyperparams:
  n_steps: 1024           # per env
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
out_dir: runs/ppo_dense_residual_shippable
