# PPO on PickDense-v0 from privileged state, started from the oracle's behaviour clone (run
# `berry distill --config configs/distill/bc_dense_privileged.yaml` first), trained for shippable
# picks: the reward's stem term (stem_weight) costs a stem outside the scene's shippable 5-15 mm
# as much as a success earns. Otherwise configs/train/ppo_dense_privileged_finetune.yaml.
algo: ppo
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
  stem_weight: 10.0             # an unshippable stem costs a whole success (success_weight 10): it sells for nothing
history: 8                      # FrameStackObservation(8, padding_type="reset") + FlattenObservation
init_from: runs/bc_dense_privileged/best/model.zip
init_log_std: -2.0              # exploration std 0.14 of the action range's half (the clone's is 1)
value_warmup_steps: 20480       # 10 rollouts with the policy fixed while the new value network learns
n_envs: 2
vec_env: subproc
seed: 1000
eval_seed: 900000
eval_episodes: 20
eval_freq: 20000
checkpoint_freq: 50000
total_timesteps: 300000
residual: false
policy: MlpPolicy
hyperparams:
  n_steps: 1024
  batch_size: 256
  learning_rate: 0.0001
  gamma: 0.99
  ent_coef: 0.0
  clip_range: 0.1
out_dir: runs/ppo_dense_privileged_shippable
