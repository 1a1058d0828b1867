# The second stage on three scenes (configs/distill/dagger_cameras_aimed_three_scenes.yaml: the
# same scenes, seeds and settings) going on from configs/distill/dagger_dense_cameras_aimed_history_16.yaml
# (run that first), with its 16-step history:
# berry distill --config configs/distill/dagger_cameras_aimed_three_scenes_history_16.yaml
env_id: berry_env/PickDense-v0
train_env_ids: [berry_env/PickDense-v0, berry_env/PickIsolated-v0, berry_env/PickDense-v0, berry_env/PickCluster-v0]
continue_from: runs/dagger_dense_cameras_aimed_history_16
env_kwargs:
  obs_mode: cameras
teacher: oracle
teacher_options:          # baselines.oracle.OraclePolicy options [m]
  hold_tolerance: 0.010   # open the fingers within 10 mm of the stop below the berry (3 mm by default)
  cut_tolerance: 0.004    # close and cut within 4 mm of the cut aim (the paper's 1.5 mm by default)
  target_from: cameras    # the target where the two detection streams put it
history: 16               # observations the student sees (0.8 s)
net_arch: [256, 256]
seed: 1000                # training episodes: seeds 1000 + 200 x round and up (rounds 8-10: 2600-3199)
eval_seed: 900000         # held-out evaluation after each round (berry bench uses 2,000,000 and up)
eval_episodes: 50
eval_workers: 2
rounds: 11                # rounds 8, 9 and 10 after the first stage's 0-7
episodes_per_round: 200
beta0: 1.0                # round i runs the teacher's action with probability beta0 * beta_decay^i
beta_decay: 0.5
epochs: 50                # passes over all the data so far, each round
batch_size: 512
learning_rate: 0.001
cut_weight: 10            # the cut steps' weight in the loss (about 1 step in 100)
out_dir: runs/dagger_cameras_aimed_three_scenes_history_16
