# DAgger on PickIsolated-v0, the oracle taught to a student on obs_mode=privileged over its last 8 steps:
# a check of the distillation loop where the teacher's strategy is easy to follow (agents/training/distill.py).
# berry distill --config configs/distill/dagger_isolated_privileged.yaml
env_id: berry_env/PickIsolated-v0
env_kwargs:
  obs_mode: privileged
teacher: oracle
teacher_options:          # baselines.oracle.OraclePolicy options [m]
  hold_tolerance: 0.010   # open the fingers within 10 mm of the stop below the berry (3 mm by default)
  cut_tolerance: 0.004    # close and cut within 4 mm of the cut aim (the paper's 1.5 mm by default)
history: 8
net_arch: [256, 256]
seed: 1000
eval_seed: 900000
eval_episodes: 50
eval_workers: 2
rounds: 6
episodes_per_round: 30
beta0: 1.0
beta_decay: 0.5
epochs: 50
batch_size: 512
learning_rate: 0.001
cut_weight: 10            # the cut steps' weight in the loss (they are ~1 step in 50 here)
out_dir: runs/dagger_isolated_privileged
