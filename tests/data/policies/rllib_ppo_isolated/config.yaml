backend: rllib
algo: ppo
env_id: berry_env/PickIsolated-v0
env_kwargs:
  failure_weight: 10.0
seed: 1000
num_env_runners: 2
total_timesteps: 2000000
checkpoint_every: 10
hyperparams:
  train_batch_size_per_learner: 4000
  minibatch_size: 256
  num_epochs: 10
  lr: 0.0003
  gamma: 0.99
  lambda_: 0.95
  clip_param: 0.2
  entropy_coeff: 0.0
model:
  fcnet_hiddens:
  - 128
  - 128
out_dir: runs/rllib_iso2
ray: auto
