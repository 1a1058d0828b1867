# DAgger: the privileged oracle distilled into a student that sees what the oracle reads (obs_mode
# privileged) over its last 8 steps: the camera student's reference with perfect sensing
# (agents/training/distill.py):
# berry distill --config configs/distill/dagger_dense_privileged.yaml
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: privileged
teacher: oracle
teacher_options:          # baselines.oracle.OraclePolicy options [m]
  hold_tolerance: 0.010   # open the fingers within 10 mm of the stop below the berry (3 mm by default)
  cut_tolerance: 0.004    # close and cut within 4 mm of the cut aim (the paper's 1.5 mm by default)
history: 8                # observations the student sees (0.4 s)
net_arch: [256, 256]
seed: 1000                # training episodes: seeds 1000 and up, each round the next episodes_per_round
eval_seed: 900000         # held-out evaluation after each round (berry bench uses 2,000,000 and up)
eval_episodes: 50
eval_workers: 2
rounds: 12
episodes_per_round: 100
beta0: 1.0                # round i runs the teacher's action with probability beta0 * beta_decay^i
beta_decay: 0.5
epochs: 50                # passes over all the data so far, each round
batch_size: 512
learning_rate: 0.001
cut_weight: 10            # the cut steps' weight in the loss (about 1 step in 100)
out_dir: runs/dagger_dense_privileged
