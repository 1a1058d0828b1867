# PPO on PickDense-v0 from privileged state, a second stage: it goes on from the best policy of
# ppo_dense_privileged_finetune.yaml (run it first: its best, 60,000 steps after the oracle's
# behaviour clone, was shipped as ppo_dense_privileged) at a third of its learning rate, half its clip range and
# twice its rollout, so that each update moves the policy less; evaluated on 50 held-out episodes.
# berry train --config configs/train/ppo_dense_privileged_continue.yaml
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
history: 8                      # FrameStackObservation(8, padding_type="reset") + FlattenObservation
init_from: runs/ppo_dense_privileged_finetune/best/best_model.zip
init_log_std: -2.0              # its exploration std (it ended the first stage at -2.02)
value_warmup_steps: 10240       # 5 rollouts with the policy fixed while the new value network learns
n_envs: 2
vec_env: subproc
seed: 2000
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
out_dir: runs/ppo_dense_privileged_continue
