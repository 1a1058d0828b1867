"""Training with RLlib on a Ray cluster: ``berry train --config configs/rllib/<name>.yaml``.

A config with ``backend: rllib`` trains RLlib's PPO (its new API stack) on a berry_env id:
``num_env_runners`` env-runner actors (one CPU each, on any node of the cluster) sample the env,
which is registered through Ray's env registry (``ray.tune.registry.register_env``) under its
Gymnasium id, built with ``gym.make(env_id, **env_kwargs)`` and seeded from the config's
``seed`` (RLlib's ``debugging(seed=...)``, one seed per env runner).  ``hyperparams`` go to
``PPOConfig.training`` and ``model`` to the RLModule's ``DefaultModelConfig``.

Each run writes to ``out_dir``: ``config.yaml`` (the config it ran), ``progress.csv`` (per
iteration: env steps so far, the mean return and length of the iteration's episodes, env steps per
second) and ``checkpoint/`` (``Algorithm.save_to_path``, every ``checkpoint_every`` iterations and
at the end).  ``--resume DIR`` continues from such a checkpoint, its step count included.
``agents.inference.rllib_policy.RLlibPolicy`` runs a checkpoint's policy (deterministic: the
action distribution's mean) with SB3's ``predict``, so ``agents.evaluation`` evaluates it on held-out seeds like any other policy.
Needs the ``ray`` extra.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

from agents.training.config import check_config_keys, with_overrides
from berry_env.config import load_yaml

RLLIB_KEYS = {"backend", "algo", "env_id", "env_kwargs", "seed", "num_env_runners", "total_timesteps",
              "checkpoint_every", "hyperparams", "model", "out_dir", "ray"}
RLLIB_REQUIRED = {"backend", "algo", "env_id", "seed", "total_timesteps"}


def load_config(path: str | Path) -> dict:
    """Read and check an RLlib training YAML; unknown or missing keys are errors naming them."""
    cfg = check_config_keys(load_yaml(path), RLLIB_KEYS, RLLIB_REQUIRED, path)
    if cfg["backend"] != "rllib":
        raise ValueError(f"{path}: backend must be 'rllib' here, got {cfg['backend']!r}")
    if str(cfg["algo"]).lower() != "ppo":
        raise ValueError(f"{path}: algo {cfg['algo']!r}: the RLlib backend trains 'ppo'")
    cfg.setdefault("env_kwargs", {})
    cfg.setdefault("num_env_runners", 2)
    cfg.setdefault("checkpoint_every", 10)
    cfg.setdefault("hyperparams", {})
    cfg.setdefault("model", {})
    cfg.setdefault("out_dir", f"runs/{Path(path).stem}")
    cfg.setdefault("ray", "auto")
    return cfg


def is_rllib_config(path: str | Path) -> bool:
    """Whether the training YAML at ``path`` says ``backend: rllib``."""
    return load_yaml(path).get("backend") == "rllib"


def _make_env(env_config: dict):
    """The env of an RLlib env runner: ``gym.make`` of the config's id (berry_env imported in the
    runner's process, which registers the ids)."""
    import gymnasium as gym

    import berry_env  # noqa: F401

    env_config = dict(env_config)
    return gym.make(env_config.pop("env_id"), **env_config.pop("env_kwargs", {}))


def build_algorithm(cfg: dict):
    """RLlib's PPO for ``cfg`` (a loaded config), on the Ray instance this process is connected to."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env(cfg["env_id"], _make_env)
    config = (
        PPOConfig()
        .environment(cfg["env_id"], env_config={"env_id": cfg["env_id"], "env_kwargs": dict(cfg["env_kwargs"])})
        .env_runners(num_env_runners=int(cfg["num_env_runners"]), num_envs_per_env_runner=1)
        .training(**dict(cfg["hyperparams"]))
        .rl_module(model_config=DefaultModelConfig(**dict(cfg["model"])))
        .debugging(seed=int(cfg["seed"]))
    )
    return config.build_algo()


def train(cfg: dict, resume: str | Path | None = None, log=print) -> Path:
    """Train until ``cfg["total_timesteps"]`` env steps (counting those of a run resumed from the
    checkpoint ``resume``); returns the final checkpoint's folder."""
    import yaml

    from agents.evaluation.ray_tasks import connected

    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    checkpoint = out / "checkpoint"
    with connected(cfg["ray"]):
        algo = build_algorithm(cfg)
        try:
            if resume is not None:
                algo.restore_from_path(str(Path(resume).resolve()))
            steps = _lifetime_steps(algo)
            new_log = not (out / "progress.csv").exists()
            with open(out / "progress.csv", "a", newline="", encoding="utf-8") as fh:
                writer = csv.writer(fh)
                if new_log:
                    writer.writerow(["iteration", "env_steps", "episode_return_mean", "episode_len_mean",
                                     "env_steps_per_s"])
                while steps < cfg["total_timesteps"]:
                    t0, before = time.perf_counter(), steps
                    result = algo.train()
                    steps = _lifetime_steps(algo, result)
                    runners = result.get("env_runners", {})
                    # this iteration's own count: a restored run's lifetime count appears only after its first iteration
                    sampled = runners.get("num_env_steps_sampled") or (steps - before)
                    rate = sampled / max(time.perf_counter() - t0, 1e-9)
                    row = [result["training_iteration"], steps, runners.get("episode_return_mean"),
                           runners.get("episode_len_mean"), round(rate, 1)]
                    writer.writerow(row)
                    fh.flush()
                    log(f"iteration {row[0]}: {steps} env steps, return {row[2]}, {rate:.0f} env steps/s")
                    if result["training_iteration"] % int(cfg["checkpoint_every"]) == 0:
                        algo.save_to_path(str(checkpoint.resolve()))
            algo.save_to_path(str(checkpoint.resolve()))
        finally:
            algo.stop()
    return checkpoint


def _lifetime_steps(algo, result: dict | None = None) -> int:
    """Env steps sampled over the algorithm's whole life (a restored run's included)."""
    if result is not None and "num_env_steps_sampled_lifetime" in result:
        return int(result["num_env_steps_sampled_lifetime"])
    from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

    value = algo.metrics.peek(NUM_ENV_STEPS_SAMPLED_LIFETIME, default=0)
    return int(value or 0)


def run_command(args) -> int:
    """``berry train`` on a ``backend: rllib`` config, with its parsed flags
    (``agents.training.train.add_arguments``)."""
    cfg = with_overrides(load_config(args.config), total_timesteps=args.total_timesteps, out_dir=args.out)
    checkpoint = train(cfg, args.resume, log=(lambda *_: None) if args.no_progress else print)
    print(f"trained RLlib PPO on {cfg['env_id']}: {checkpoint}")
    return 0


__all__ = ["build_algorithm", "is_rllib_config", "load_config", "run_command", "train"]
