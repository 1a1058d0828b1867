"""Making policies: SB3 training from a YAML config (``train``), DAgger distillation of a privileged
teacher into a student (``distill``, ``fitting``, ``closing_head``; round 0 from a recorded dataset:
``recorded``), offline RL on recorded datasets with d3rlpy's IQL (``offline``), RLlib's PPO on a Ray cluster
(``rllib``), rl-zoo3 and Optuna (``zoo``), and the vectorised envs they train in (``vec_env``).
It builds on ``agents.inference`` (what a trained policy is) and ``agents.evaluation`` (held-out
evaluation)."""
