# PPO on PickDense-v0 from privileged state, started from the oracle's DAgger student (run
# `berry distill --config configs/distill/dagger_dense_privileged_long.yaml` first; its last round,
# 7, which picks 86 % of the validation episodes where its best round on the held-out ones, 2,
# picks 70 %). The student's input is kept: obs_mode privileged over the last 8 steps. The step
# size is the second privileged stage's (learning rate 3e-5, clip 0.05, rollouts of 2,048 steps),
# so that each update moves a policy that already follows the oracle little. Its checkpoints pick
# 83-85 % of the validation episodes (docs/experiments.md), so it is not shipped:
# berry train --config configs/train/ppo_dense_privileged_dagger.yaml
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
history: 8                      # FrameStackObservation(8, padding_type="reset") + FlattenObservation
init_from: runs/dagger_dense_privileged_long/round_7/model.zip
init_log_std: -2.0              # exploration std 0.14 of the action range's half (the student's is 1)
value_warmup_steps: 20480       # 10 rollouts with the policy fixed while the new value network learns
n_envs: 2
vec_env: subproc
seed: 3000
eval_seed: 900000
eval_episodes: 50
eval_freq: 20000
checkpoint_freq: 20000
total_timesteps: 200000
residual: false
policy: MlpPolicy
hyperparams:
  n_steps: 2048
  batch_size: 256
  learning_rate: 0.00003
  gamma: 0.99
  ent_coef: 0.0
  clip_range: 0.05
out_dir: runs/ppo_dense_privileged_dagger
