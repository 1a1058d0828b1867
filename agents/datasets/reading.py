"""Reading a dataset that ``berry collect`` wrote: its folder, its metadata (plain JSON, read without
Minari), its episodes and their metadata (through Minari), and the outcome counts that its
episode metadata holds (``berry datasets``).

A dataset is named by its folder ``OUT`` (Minari's storage in ``OUT/data``) or by the storage
folder itself (the one that holds ``metadata.json`` and ``main_data.hdf5``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.datasets.minari_writer import DATA_FOLDER, require_minari

METADATA_FILE = "metadata.json"
"""Minari's dataset metadata, in the storage folder."""
OUTCOMES = ("success", "damage_free_success", "shippable_success")
"""The evaluator's outcome flags that each episode's metadata holds, as ``berry eval`` counts them."""


def storage_folder(path: str | Path) -> Path:
    """The Minari storage folder of the dataset ``path``: ``path/data`` where that holds
    ``metadata.json``, else ``path`` where it does; ValueError naming ``path`` otherwise."""
    path = Path(path)
    for folder in (path / DATA_FOLDER, path):
        if (folder / METADATA_FILE).is_file():
            return folder
    raise ValueError(f"dataset {str(path)!r} is not a berry collect dataset (no {DATA_FOLDER}/{METADATA_FILE} there)")


def read_metadata(path: str | Path) -> dict:
    """The dataset metadata of ``path`` (Minari's keys and ``berry collect``'s), read as JSON: no
    Minari import."""
    return json.loads((storage_folder(path) / METADATA_FILE).read_text(encoding="utf-8"))


def open_dataset(path: str | Path):
    """``minari.MinariDataset`` of the dataset ``path`` (ImportError saying what to install where
    Minari is missing)."""
    minari = require_minari()
    return minari.MinariDataset(storage_folder(path))


def episode_metadata(dataset, episodes: int | None = None) -> list[dict]:
    """The metadata of the first ``episodes`` episodes of ``dataset`` (all by default), in order:
    ``seed``, ``episode_hash``, ``steps`` and the outcome flags, as plain Python values."""
    n = dataset.total_episodes if episodes is None else episodes
    plain = []
    for meta in dataset.storage.get_episode_metadata(range(n)):
        plain.append({key: value.item() if hasattr(value, "item") else value for key, value in meta.items()})
    return plain


def outcome_counts(path: str | Path) -> dict:
    """What the dataset ``path`` holds, counted from its metadata and its episodes' metadata:
    ``dataset_id``, ``env_id``, ``env_kwargs``, ``policy``, ``episodes``, ``steps``, the first and
    last seed, and for each of :data:`OUTCOMES` the number of episodes with that outcome and its
    share of the episodes (``<outcome>_rate``)."""
    dataset = open_dataset(path)
    info = dataset.storage.metadata
    metas = episode_metadata(dataset)
    n = len(metas)
    counts = {
        "dataset": str(path),
        "dataset_id": info["dataset_id"],
        "env_id": info.get("env_id"),
        "env_kwargs": info.get("env_kwargs"),
        "policy": info.get("policy"),
        "episodes": n,
        "steps": int(sum(int(m["steps"]) for m in metas)),
        "first_seed": int(metas[0]["seed"]) if metas else None,
        "last_seed": int(metas[-1]["seed"]) if metas else None,
    }
    for outcome in OUTCOMES:
        wins = sum(bool(m[outcome]) for m in metas)
        counts[outcome] = wins
        counts[f"{outcome}_rate"] = wins / n if n else 0.0
    return counts


def counts_table(rows: list[dict]) -> str:
    """:func:`outcome_counts` rows as a Markdown table: each outcome as ``k/n (rate)``."""
    header = ("| dataset | policy | env | episodes | steps | seeds | success | damage-free | shippable |\n"
              "|---|---|---|---:|---:|---|---:|---:|---:|")
    lines = [header]
    for r in rows:
        cells = [f"{r[o]}/{r['episodes']} ({r[f'{o}_rate']:.0%})" for o in OUTCOMES]
        lines.append(f"| {r['dataset_id']} | {r['policy']} | {r['env_id']} {json.dumps(r['env_kwargs'])} | "
                     f"{r['episodes']} | {r['steps']} | {r['first_seed']}..{r['last_seed']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``berry datasets``'s arguments, on ``parser``."""
    parser.add_argument("datasets", nargs="+", metavar="DIR", help="dataset folders written by berry collect")
    parser.add_argument("--json", default=None, help="also write the counts to this JSON file")
    return parser


def run_command(args: argparse.Namespace) -> int:
    """``berry datasets``: each dataset's episodes, steps, seeds and outcome counts, from its
    stored episode metadata, as a Markdown table."""
    rows = [outcome_counts(path) for path in args.datasets]
    print(counts_table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0


__all__ = ["METADATA_FILE", "OUTCOMES", "add_arguments", "counts_table", "episode_metadata", "open_dataset",
           "outcome_counts", "read_metadata", "run_command", "storage_folder"]
