# The camera student for the realistic camera model with its lost-track reset
# (camera_track_reset_s): DAgger from the oracle aimed by the two cameras that backs off while
# both streams have lost the target (back_off_when_lost), starting from the student of
# dagger_realistic_suite.yaml (agents/policies/starts/student_dense_cameras_realistic_suite.zip,
# shipped as student_dense_cameras until a run of this recipe replaced it), every training
# episode's sensing and plant drawn between nominal and the perturbation suite's realistic ends
# (agents.evaluation.perturbations; the held-out evaluation stays nominal).
# The recipe of dagger_realistic_recovery.yaml, with each round judged on 200 held-out episodes
# (seeds 900,000-199) instead of 50: on 50 a rate's 95 % interval is about +/-13 points, wider than
# the spread of that run's rounds (64-78 % damage-free), which it could not tell apart.
#   berry distill --config configs/distill/dagger_realistic_recovery_heldout_200.yaml   # runs/dagger_realistic_recovery_heldout_200/
env_id: berry_env/PickDense-v0
env_kwargs:
  obs_mode: cameras
teacher: oracle
teacher_options:
  hold_tolerance: 0.01
  cut_tolerance: 0.004
  target_from: cameras
  back_off_when_lost: 0.5
student_init: agents/policies/starts/student_dense_cameras_realistic_suite.zip
history: 8
net_arch: [256, 256]
standardise: true
rounds: 6
episodes_per_round: 200
beta0: 0.5
beta_decay: 0.5
epochs: 50
cut_weight: 10
learning_rate: 0.001
seed: 12000
eval_seed: 900000
eval_episodes: 200
eval_workers: 2
train_env_ids:
  - berry_env/PickDense-v0
  - berry_env/PickIsolated-v0
  - berry_env/PickDense-v0
  - berry_env/PickCluster-v0
handover: paper_bottom_view
randomise: suite
