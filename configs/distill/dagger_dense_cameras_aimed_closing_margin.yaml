# configs/distill/dagger_dense_cameras_aimed.yaml (the same teacher, student, seeds and settings)
# with the servo's shut labels fitted 1.0 past the action's bound on the steps where the teacher
# closes on the target (close_margin, close_margin_steps: closing; agents/training/distill.py fit_targets),
# so that where those labels mix with open ones the fitted command shuts the fingers, while the
# approach's labels are fitted as they are:
# berry distill --config configs/distill/dagger_dense_cameras_aimed_closing_margin.yaml
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
teacher: oracle
teacher_options:          # baselines.oracle.OraclePolicy options [m]
  hold_tolerance: 0.010   # open the fingers within 10 mm of the stop below the berry (3 mm by default)
  cut_tolerance: 0.004    # close and cut within 4 mm of the cut aim (the paper's 1.5 mm by default)
  target_from: cameras    # the target where the two detection streams put it
history: 8                # observations the student sees (0.4 s)
net_arch: [256, 256]
seed: 1000                # training episodes: seeds 1000 and up, each round the next episodes_per_round
eval_seed: 900000         # held-out evaluation after each round (berry bench uses 2,000,000 and up)
eval_episodes: 50
eval_workers: 2
rounds: 8
episodes_per_round: 200
beta0: 1.0                # round i runs the teacher's action with probability beta0 * beta_decay^i
beta_decay: 0.5
epochs: 50                # passes over all the data so far, each round
batch_size: 512
learning_rate: 0.001
cut_weight: 10            # the cut steps' weight in the loss (about 1 step in 100)
close_margin: 1.0         # the servo's shut label (-1) fitted as -2.0 (as far below the bound as a
                          # half-open command, 0, lies above it: where the two mix, the fitted command
                          # shuts the fingers, under the cut's 0.6 deg, once about half the labels shut) ...
close_margin_steps: closing  # ... on the steps where the teacher closes on the target
out_dir: runs/dagger_dense_cameras_aimed_closing_margin
