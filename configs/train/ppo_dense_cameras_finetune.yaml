# PPO on PickDense-v0 fine-tuning the DAgger student on both cameras (run `berry distill --config
# configs/distill/dagger_dense_cameras.yaml` first; its best round): the student's input is kept,
# obs_mode cameras (the default observation and both camera streams) over the last 8 steps.
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
history: 8                      # FrameStackObservation(8, padding_type="reset") + FlattenObservation
init_from: runs/dagger_dense_cameras/best/model.zip
init_log_std: -2.0              # exploration std 0.14 of the action range's half (the clone's is 1)
value_warmup_steps: 20480       # 10 rollouts with the policy fixed while the new value network learns
n_envs: 2
vec_env: subproc
seed: 1000
eval_seed: 900000
eval_episodes: 20
eval_freq: 20000
checkpoint_freq: 50000
total_timesteps: 200000
residual: false
policy: MlpPolicy
hyperparams:
  n_steps: 1024
  batch_size: 256
  learning_rate: 0.0001
  gamma: 0.99
  ent_coef: 0.0
  clip_range: 0.1
out_dir: runs/ppo_dense_cameras_finetune
