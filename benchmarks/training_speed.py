"""PPO's training speed with RLlib and with stable-baselines3 on the same env and machine: env
steps per second of wall time, sampling and updates together, from the first rollout on.

    python benchmarks/training_speed.py [--config configs/rllib/ppo_isolated.yaml] [--iterations 5] [--json out.json]

Both run the RLlib config's env (with its env kwargs), seed, network and PPO settings: RLlib
with the config's env runners (one Ray instance started for it), SB3 with as many
``PollingSubprocVecEnv`` workers (``berry train``'s vector env), the rollout split over them
(``n_steps = train_batch_size_per_learner / workers``), one torch thread, on the CPU.  Each
trains ``--iterations`` rollouts of ``train_batch_size_per_learner`` steps; the first one's
set-up (workers starting, Ray's start) is left out of RLlib's figure by timing from the end of
its first iteration, and SB3's likewise.  Needs the ``ray`` and ``train`` extras.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

from agents.training import rllib as rllib_train

SB3_KEYS = {"minibatch_size": "batch_size", "num_epochs": "n_epochs", "lr": "learning_rate", "gamma": "gamma",
            "lambda_": "gae_lambda", "clip_param": "clip_range", "entropy_coeff": "ent_coef"}
"""RLlib's PPO settings and their names in SB3's PPO."""


def rllib_speed(cfg: dict, iterations: int) -> dict:
    from agents.evaluation.ray_tasks import connected

    with connected("local"):
        algo = rllib_train.build_algorithm(cfg)
        try:
            first = algo.train()  # the first rollout: workers warm up
            before = rllib_train._lifetime_steps(algo, first)
            t0 = time.perf_counter()
            for _ in range(iterations - 1):
                result = algo.train()
            wall = time.perf_counter() - t0
            steps = rllib_train._lifetime_steps(algo, result) - before
        finally:
            algo.stop()
    return {"library": "RLlib (new API stack)", "workers": int(cfg["num_env_runners"]), "env_steps": steps,
            "wall_s": wall, "steps_per_s": steps / wall}


def sb3_speed(cfg: dict, iterations: int) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.training.train import build_vec_env

    torch.set_num_threads(1)
    workers = int(cfg["num_env_runners"])
    batch = int(cfg["hyperparams"]["train_batch_size_per_learner"])
    hyper = {SB3_KEYS[k]: v for k, v in cfg["hyperparams"].items() if k in SB3_KEYS}
    env = build_vec_env({"env_id": cfg["env_id"], "env_kwargs": dict(cfg["env_kwargs"]), "residual": False,
                         "residual_scale": 0.0, "vec_env": "subproc"}, workers, int(cfg["seed"]), None)

    class FirstRollout(BaseCallback):
        """The time and step count at the end of the first rollout's update (the second rollout's start)."""

        def __init__(self):
            super().__init__()
            self.mark = None

        def _on_rollout_start(self) -> None:
            if self.mark is None and self.num_timesteps > 0:
                self.mark = (time.perf_counter(), self.num_timesteps)

        def _on_step(self) -> bool:
            return True

    model = PPO("MlpPolicy", env, n_steps=batch // workers, seed=int(cfg["seed"]), device="cpu", verbose=0,
                policy_kwargs={"net_arch": list(cfg["model"]["fcnet_hiddens"])}, **hyper)
    mark = FirstRollout()
    model.learn(total_timesteps=batch * iterations, callback=mark)
    wall = time.perf_counter() - mark.mark[0]
    steps = int(model.num_timesteps) - mark.mark[1]
    env.close()
    return {"library": "stable-baselines3", "workers": workers, "env_steps": steps, "wall_s": wall,
            "steps_per_s": steps / wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="configs/rllib/ppo_isolated.yaml")
    parser.add_argument("--iterations", type=int, default=5, help="rollouts of train_batch_size_per_learner steps")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if args.iterations < 2:
        parser.error(f"--iterations must be >= 2 (the first is left out), got {args.iterations}")
    cfg = rllib_train.load_config(args.config)
    rows = [sb3_speed(cfg, args.iterations), rllib_speed(cfg, args.iterations)]
    print(f"\n{cfg['env_id']} {cfg['env_kwargs']}, PPO, {platform.processor() or platform.machine()}, "
          f"rollouts of {cfg['hyperparams']['train_batch_size_per_learner']} steps, the first left out\n")
    print("| library | env workers | env steps | wall [s] | env steps/s |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['library']} | {r['workers']} | {r['env_steps']} | {r['wall_s']:.1f} | {r['steps_per_s']:.0f} |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"config": args.config, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
