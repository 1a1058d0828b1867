"""``berry offline --config configs/offline/<name>.yaml``: offline RL on recorded datasets with
d3rlpy's Implicit Q-Learning (IQL; Kostrikov, Nair & Levine 2022), evaluated by the project's
evaluator.

The transitions are the episodes of the config's ``datasets`` (``berry collect``'s, all on one env
with the same kwargs), each step's observation stacked with the ``history - 1`` before it as a
``berry distill`` student's input is (``agents.training.recorded.stacked_episodes``), into a
d3rlpy ``MDPDataset``: observations, actions (the recorded ones, as labels are made), rewards,
terminals (the env's terminations) and timeouts (its truncations, the time limit).  IQL's networks
(``net_arch`` for the actor, the two critics and the value function) are fitted for ``steps``
gradient steps in batches of ``batch_size`` on standardised observations; the model is saved as
``OUT/model.d3`` with ``OUT/config.yaml`` (the config, with the env and its kwargs) beside it,
d3rlpy's loss log in ``OUT/d3rlpy_logs/``, then evaluated on ``eval_episodes`` episodes from
``eval_seed`` (the validation seeds, 3,000,000 on) through ``agents.evaluation.evaluate`` as
``berry eval`` runs the ``module:factory`` policy ``agents.inference.d3rlpy_policy:d3rlpy_policy``;
the result is ``OUT/eval.json``.  Needs d3rlpy (the ``offline`` extra) and Minari (``datasets``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import yaml

from agents.arguments import positive_int
from agents.training.config import check_config_keys, with_overrides
from berry_env.config import load_yaml

OFFLINE_KEYS = {"datasets", "history", "net_arch", "steps", "steps_per_epoch", "batch_size", "learning_rate",
                "gamma", "expectile", "weight_temp", "seed", "eval_seed", "eval_episodes", "eval_workers", "out_dir"}
REQUIRED = {"datasets", "history", "steps"}
POLICY = "agents.inference.d3rlpy_policy:d3rlpy_policy"
"""The ``module:factory`` policy that runs a saved model (its option ``model``)."""


def _whole(cfg: dict, key: str, path) -> None:
    if not (isinstance(cfg[key], int) and not isinstance(cfg[key], bool) and cfg[key] >= 1):
        raise ValueError(f"{path}: {key} must be a whole number >= 1, got {cfg[key]!r}")


def load_config(path: str | Path) -> dict:
    """Read and check an offline RL YAML (unknown or missing keys, bad values and datasets that do
    not share one env and its kwargs are an error naming them); the env and its kwargs are the
    datasets', set as ``env_id`` and ``env_kwargs``."""
    from agents.datasets.reading import read_metadata
    from agents.training.recorded import check_dataset

    cfg = check_config_keys(load_yaml(path), OFFLINE_KEYS, REQUIRED, path)
    cfg.setdefault("net_arch", [256, 256])
    cfg.setdefault("steps_per_epoch", 5000)
    cfg.setdefault("batch_size", 256)
    cfg.setdefault("learning_rate", 3e-4)
    cfg.setdefault("gamma", 0.99)
    cfg.setdefault("expectile", 0.7)
    cfg.setdefault("weight_temp", 3.0)
    cfg.setdefault("seed", 1000)
    cfg.setdefault("eval_seed", 3_000_000)
    cfg.setdefault("eval_episodes", 100)
    cfg.setdefault("eval_workers", 1)
    cfg.setdefault("out_dir", f"runs/{Path(path).stem}")
    for key in ("history", "steps", "steps_per_epoch", "batch_size", "eval_episodes", "eval_workers"):
        _whole(cfg, key, path)
    names = cfg["datasets"]
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise ValueError(f"{path}: datasets must be a non-empty list of dataset folders, got {names!r}")
    first = read_metadata(names[0])
    cfg["env_id"], cfg["env_kwargs"] = first["env_id"], first.get("env_kwargs") or {}
    for name in names:
        check_dataset(name, [cfg["env_id"]], cfg["env_kwargs"], 1, str(path))
    for key in ("learning_rate", "gamma", "expectile", "weight_temp"):
        if not (isinstance(cfg[key], (int, float)) and not isinstance(cfg[key], bool) and cfg[key] > 0):
            raise ValueError(f"{path}: {key} must be a number > 0, got {cfg[key]!r}")
    if not cfg["gamma"] <= 1.0 or not cfg["expectile"] < 1.0:
        raise ValueError(f"{path}: gamma must be <= 1 and expectile < 1, got {cfg['gamma']!r}, {cfg['expectile']!r}")
    return cfg


def transitions(names: list[str], history: int) -> dict:
    """The episodes of the datasets ``names``, in order, as the flat arrays of a d3rlpy
    ``MDPDataset``: ``observations`` (stacked student inputs, float32), ``actions`` (float32),
    ``rewards`` (float32), ``terminals`` and ``timeouts`` (float32 0/1, each episode's last step
    one of them), with ``episodes`` and ``success`` (the recorded damage-free outcomes' count)."""
    from agents.training.recorded import stacked_episodes

    parts = {key: [] for key in ("observations", "actions", "rewards", "terminals", "timeouts")}
    episodes = wins = 0
    for name in names:
        for episode in stacked_episodes(name, history):
            parts["observations"].append(episode["inputs"])
            parts["actions"].append(episode["labels"])
            parts["rewards"].append(episode["rewards"].astype(np.float32))
            parts["terminals"].append(episode["terminations"].astype(np.float32))
            parts["timeouts"].append(episode["truncations"].astype(np.float32))
            episodes += 1
            wins += bool(episode["meta"]["damage_free_success"])
    arrays = {key: np.concatenate(value) for key, value in parts.items()}
    return {**arrays, "episodes": episodes, "success": wins}


def _iql(cfg: dict):
    """d3rlpy's IQL with the config's settings, on standardised observations, on the CPU."""
    from agents.inference.d3rlpy_policy import require_d3rlpy

    d3rlpy = require_d3rlpy()
    from d3rlpy.models.encoders import VectorEncoderFactory
    from d3rlpy.preprocessing import StandardObservationScaler

    encoder = VectorEncoderFactory(hidden_units=list(cfg["net_arch"]))
    return d3rlpy.algos.IQLConfig(
        observation_scaler=StandardObservationScaler(), batch_size=cfg["batch_size"], gamma=cfg["gamma"],
        actor_learning_rate=cfg["learning_rate"], critic_learning_rate=cfg["learning_rate"],
        expectile=cfg["expectile"], weight_temp=cfg["weight_temp"], actor_encoder_factory=encoder,
        critic_encoder_factory=encoder, value_encoder_factory=encoder,
    ).create(device="cpu:0")


def train_offline(cfg: dict, log=print, progress: bool = True) -> dict:
    """Fit IQL to the config's datasets, save it and evaluate it (the module docstring); returns
    the evaluator's result with ``train_wall_s``, ``steps`` and ``transitions`` added, also
    written to ``OUT/eval.json``."""
    import torch

    from agents.evaluation import evaluate, write_json
    from agents.inference.d3rlpy_policy import CONFIG_FILE, require_d3rlpy

    d3rlpy = require_d3rlpy()
    from d3rlpy.dataset import MDPDataset
    from d3rlpy.logging import FileAdapterFactory

    torch.set_num_threads(1)
    d3rlpy.seed(cfg["seed"])
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    data = transitions(cfg["datasets"], cfg["history"])
    dataset = MDPDataset(data["observations"], data["actions"], data["rewards"], data["terminals"],
                         data["timeouts"])
    log(f"{data['episodes']} episodes ({data['success']} damage-free picks), {len(data['actions'])} steps, "
        f"inputs of {data['observations'].shape[1]} values")
    algo = _iql(cfg)
    epochs = -(-cfg["steps"] // cfg["steps_per_epoch"])
    t0 = time.time()
    algo.fit(dataset, n_steps=cfg["steps"], n_steps_per_epoch=min(cfg["steps_per_epoch"], cfg["steps"]),
             experiment_name="iql", with_timestamp=False, show_progress=progress, save_interval=epochs,
             logger_adapter=FileAdapterFactory(root_dir=str(out / "d3rlpy_logs")))
    wall = time.time() - t0
    model = out / "model.d3"
    algo.save(str(model))
    (out / CONFIG_FILE).write_text(yaml.safe_dump({**cfg, "algo": "iql", "d3rlpy_version": d3rlpy.__version__},
                                                  sort_keys=True), encoding="utf-8")
    log(f"fitted IQL for {cfg['steps']} steps in {wall:.0f} s: {model}")
    result = evaluate(POLICY, cfg["env_id"], cfg["eval_episodes"], cfg["eval_seed"], cfg["eval_workers"],
                      dict(cfg["env_kwargs"]), progress=progress, policy_options={"model": str(model)})
    result.update({"train_wall_s": round(wall, 1), "steps": cfg["steps"], "transitions": int(len(data["actions"]))})
    write_json(result, out / "eval.json")
    log(f"{cfg['eval_episodes']} episodes from seed {cfg['eval_seed']}: damage-free "
        f"{result['damage_free_success_rate']:.1%}, shippable {result['shippable_success_rate']:.1%}")
    return result


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``berry offline``'s flags, on ``parser``."""
    parser.add_argument("--config", required=True, help="an offline RL YAML (configs/offline/*.yaml)")
    parser.add_argument("--steps", type=positive_int, default=None, help="override the config's gradient steps")
    parser.add_argument("--eval-episodes", type=positive_int, default=None, help="override the config's eval_episodes")
    parser.add_argument("--out", default=None, help="override the config's out_dir")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser


def run_command(args: argparse.Namespace) -> int:
    """``berry offline`` with parsed ``args``."""
    cfg = with_overrides(load_config(args.config), steps=args.steps, eval_episodes=args.eval_episodes,
                         out_dir=args.out)
    result = train_offline(cfg, progress=not args.no_progress)
    out = Path(cfg["out_dir"])
    print(json.dumps({k: result[k] for k in ("damage_free_success_rate", "shippable_success_rate", "train_wall_s")}))
    print(f"model: {out / 'model.d3'} (berry eval --policy {POLICY} --policy-options "
          f"'{{\"model\": \"{out / 'model.d3'}\"}}' --env {cfg['env_id']} --env-kwargs '{json.dumps(cfg['env_kwargs'])}')")
    return 0


def main(argv=None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="berry offline", description=__doc__.split("\n\n")[0]))
    return run_command(parser.parse_args(argv))


__all__ = ["OFFLINE_KEYS", "POLICY", "add_arguments", "load_config", "main", "run_command", "train_offline",
           "transitions"]
