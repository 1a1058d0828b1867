# Behaviour cloning of the oracle on PickDense-v0 by a student that sees the default observation
# and both camera streams (obs_mode cameras: the platform camera's and the container camera's)
# over its last 8 steps, from 200 of the oracle's own episodes (beta_decay 1) (agents/training/distill.py):
# berry distill --config configs/distill/bc_dense_cameras.yaml
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
teacher: oracle
teacher_options:          # baselines.oracle.OraclePolicy options [m]
  hold_tolerance: 0.010   # open the fingers within 10 mm of the stop below the berry (3 mm by default)
  cut_tolerance: 0.004    # close and cut within 4 mm of the cut aim (the paper's 1.5 mm by default)
  realign_before_cut: false  # cut once closed and settled: the student cannot see the peduncle then
  approach_on_first_look: true  # the stop where the fingers open placed by the first look, as the student can
history: 8                # observations the student sees (0.4 s)
net_arch: [256, 256]
seed: 1000
eval_seed: 900000
eval_episodes: 50
eval_workers: 2
rounds: 2
episodes_per_round: 100
beta0: 1.0
beta_decay: 1.0           # the teacher acts at every step of every round
epochs: 300
batch_size: 512
learning_rate: 0.001
cut_weight: 10
out_dir: runs/bc_dense_cameras
