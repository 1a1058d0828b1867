# RLlib PPO (new API stack) on PickIsolated-v0, the default observation, from scratch, trained
# for shippable picks: ppo_isolated.yaml with the reward's stem term on (stem_weight: 10, as much
# as a success earns, so a cut outside the 5-15 mm stem spec by 5 mm or more earns nothing).
# berry train --config configs/rllib/ppo_isolated_shippable.yaml (needs the ray extra; docs/cluster.md)
backend: rllib
algo: ppo
env_id: berry_env/PickIsolated-v0
env_kwargs:               # reward terms (berry_env.tasks.pick)
  failure_weight: 10.0    # a cut that fails costs more than an episode of time and alignment penalties
  stem_weight: 10.0       # -10 x min(|stem error| / 5 mm, 1) on the cut: the stem outside its spec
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
out_dir: runs/rllib_ppo_isolated_shippable
ray: auto                 # join this machine's Ray instance or start one; or HOST:PORT
