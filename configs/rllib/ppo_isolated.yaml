# RLlib PPO (new API stack) on PickIsolated-v0, the default observation, from scratch:
# berry train --config configs/rllib/ppo_isolated.yaml (needs the ray extra; docs/cluster.md)
backend: rllib
algo: ppo
env_id: berry_env/PickIsolated-v0
env_kwargs:               # reward terms (berry_env.tasks.pick): a cut that fails costs more than an episode of
  failure_weight: 10.0    # time and alignment penalties, so "cut at once" (-2 by default) is not the best a new policy finds
seed: 1000                # env runners: seeds from 1000 (RLlib's debugging(seed=...))
num_env_runners: 2        # one per core of the 2-core machine
total_timesteps: 1000000
checkpoint_every: 10      # iterations
hyperparams:              # PPOConfig.training(...)
  train_batch_size_per_learner: 4000
  minibatch_size: 256
  num_epochs: 10
  lr: 0.0003
  gamma: 0.99
  lambda_: 0.95
  clip_param: 0.2
  entropy_coeff: 0.0
model:                    # DefaultModelConfig(...)
  fcnet_hiddens: [128, 128]
out_dir: runs/rllib_ppo_isolated
ray: auto                 # join this machine's Ray instance or start one; or HOST:PORT
