"""``berry train --config configs/train/<name>.yaml``: train a stable-baselines3 policy.

Everything comes from the YAML (seeds, env id and kwargs, algorithm and its
hyperparameters, vectorisation, evaluation and checkpoint cadence) and is
saved beside the model as ``config.yaml``.  The run folder gets:

* ``model.zip``: the final model; ``checkpoints/``: periodic checkpoints;
* ``best/best_model.zip``: the best model on the held-out evaluation seeds;
* ``eval/evaluations.npz``: EvalCallback's log, with ``successes`` (``is_success``);
* ``tb/``: TensorBoard logs; ``monitor/``: Monitor CSVs with ``is_success``.

Training envs are seeded ``seed, seed + 1, ...`` (one per worker, each
continuing its own RNG), the evaluation env ``eval_seed`` (far from the
training seeds: held out), re-seeded before every evaluation so that each
evaluation replays the same episodes.  Workers are ``SubprocVecEnv`` processes started by
``forkserver`` (SB3's default), built from ``gym.make`` of the registered id.
``--resume CHECKPOINT.zip`` continues a run from a checkpoint.
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import time
from pathlib import Path

import gymnasium as gym
import yaml

import berry_env  # noqa: F401

TRAIN_KEYS = {
    "algo", "env_id", "env_kwargs", "n_envs", "vec_env", "seed", "eval_seed", "eval_episodes", "eval_freq",
    "total_timesteps", "checkpoint_freq", "residual", "residual_scale", "policy", "policy_kwargs", "hyperparams",
    "out_dir", "device", "torch_threads",
}
REQUIRED = {"algo", "env_id", "total_timesteps", "seed", "eval_seed"}


def load_config(path: str | Path) -> dict:
    """Read and check a training YAML; unknown keys are an error naming them."""
    with open(path, encoding="utf-8") as fh:
        cfg = yaml.safe_load(fh) or {}
    unknown = sorted(set(cfg) - TRAIN_KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; valid keys: {sorted(TRAIN_KEYS)}")
    missing = sorted(REQUIRED - set(cfg))
    if missing:
        raise ValueError(f"{path}: missing key(s) {missing}")
    cfg.setdefault("env_kwargs", {})
    cfg.setdefault("n_envs", 2)
    cfg.setdefault("vec_env", "subproc")
    cfg.setdefault("eval_episodes", 20)
    cfg.setdefault("eval_freq", 10_000)
    cfg.setdefault("checkpoint_freq", 50_000)
    cfg.setdefault("residual", False)
    cfg.setdefault("residual_scale", 0.5)
    cfg.setdefault("policy", "MlpPolicy")
    cfg.setdefault("policy_kwargs", {})
    cfg.setdefault("hyperparams", {})
    cfg.setdefault("out_dir", f"runs/{Path(path).stem}")
    cfg.setdefault("device", "cpu")
    if cfg["vec_env"] not in ("subproc", "dummy"):
        raise ValueError(f"{path}: vec_env must be 'subproc' or 'dummy', got {cfg['vec_env']!r}")
    return cfg


def make_env(env_id: str, env_kwargs: dict, residual: bool, residual_scale: float):
    """One env, as a top-level function so that SubprocVecEnv workers can rebuild it."""
    env = gym.make(env_id, **env_kwargs)
    if residual:
        from agents.residual import ResidualWrapper

        env = ResidualWrapper(env, residual_scale)
    return env


def _algo(name: str):
    import stable_baselines3 as sb3

    table = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C}
    try:
        import sb3_contrib

        table.update({"tqc": sb3_contrib.TQC, "recurrentppo": sb3_contrib.RecurrentPPO})
    except ImportError:
        pass
    if name.lower() not in table:
        raise ValueError(f"unknown algo {name!r}; available: {sorted(table)}")
    return table[name.lower()]


def build_vec_env(cfg: dict, n_envs: int, seed: int, monitor_dir: Path | None, force_subproc: bool = False):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fn = functools.partial(make_env, cfg["env_id"], cfg["env_kwargs"], cfg["residual"], cfg["residual_scale"])
    cls = SubprocVecEnv if (cfg["vec_env"] == "subproc" and (n_envs > 1 or force_subproc)) else DummyVecEnv
    return make_vec_env(fn, n_envs=n_envs, seed=seed, vec_env_cls=cls,
                        monitor_dir=str(monitor_dir) if monitor_dir else None,
                        monitor_kwargs={"info_keywords": ("is_success",)})


def _seeded_eval_callback(eval_seed: int, **kwargs):
    """SB3's EvalCallback, but every evaluation replays the same held-out episodes (seeds from
    ``eval_seed``): the stock one continues the eval env's RNG, so each evaluation sees other
    episodes and the best model is picked on noise as much as on skill."""
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(eval_seed)
            return super()._on_step()

    return SeededEvalCallback(**kwargs)


def train(cfg: dict, resume: str | None = None, progress_bar: bool = True) -> Path:
    """Train as the config says; returns the run folder."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    # small MLPs: one thread is faster than two fighting the env workers for the 2 cores
    torch.set_num_threads(cfg.get("torch_threads", 1))
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=True))
    env = build_vec_env(cfg, cfg["n_envs"], cfg["seed"], out / "monitor")
    # the same VecEnv class as training (SB3's EvalCallback warns otherwise)
    eval_env = build_vec_env(cfg, 1, cfg["eval_seed"], None, force_subproc=cfg["n_envs"] > 1)
    algo = _algo(cfg["algo"])
    if resume:
        model = algo.load(resume, env=env, device=cfg["device"], tensorboard_log=str(out / "tb"))
    else:
        model = algo(cfg["policy"], env, seed=cfg["seed"], verbose=0, device=cfg["device"],
                     tensorboard_log=str(out / "tb"), policy_kwargs=cfg["policy_kwargs"] or None,
                     **cfg["hyperparams"])
    per_env = max(cfg["n_envs"], 1)
    callbacks = CallbackList([
        CheckpointCallback(save_freq=max(cfg["checkpoint_freq"] // per_env, 1), save_path=str(out / "checkpoints"),
                           name_prefix="model"),
        _seeded_eval_callback(cfg["eval_seed"], eval_env=eval_env, n_eval_episodes=cfg["eval_episodes"],
                              eval_freq=max(cfg["eval_freq"] // per_env, 1), best_model_save_path=str(out / "best"),
                              log_path=str(out / "eval"), deterministic=True),
    ])
    t0 = time.time()
    model.learn(total_timesteps=cfg["total_timesteps"], callback=callbacks, progress_bar=progress_bar,
                reset_num_timesteps=resume is None)
    model.save(out / "model.zip")
    (out / "training.json").write_text(json.dumps({
        "env_steps": int(model.num_timesteps), "wall_time_s": time.time() - t0, "resumed_from": resume,
    }, indent=2))
    env.close()
    eval_env.close()
    return out


def ship(run_dir: Path, dest: Path, which: str = "best") -> Path:
    """Copy a run's model (best or final) and its config into ``dest`` (a shipped policy)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    src = run_dir / "best" / "best_model.zip" if which == "best" else run_dir / "model.zip"
    shutil.copy(src, dest)
    shutil.copy(run_dir / "config.yaml", dest.with_suffix(".yaml"))
    return dest


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="berry train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--resume", default=None, help="a checkpoint zip to continue from")
    parser.add_argument("--total-timesteps", type=int, default=None, help="override the config's total_timesteps")
    parser.add_argument("--out", default=None, help="override the config's out_dir")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    cfg = load_config(args.config)
    if args.total_timesteps is not None:
        cfg["total_timesteps"] = args.total_timesteps
    if args.out is not None:
        cfg["out_dir"] = args.out
    out = train(cfg, args.resume, progress_bar=not args.no_progress)
    print(f"trained {cfg['algo']} on {cfg['env_id']}: {out / 'model.zip'}")
    return 0
