"""``berry export``: a recorded dataset (``berry collect``'s Minari dataset) written in robomimic's
HDF5 layout, for robomimic's ``SequenceDataset`` and the tools that read that layout.

The layout is robomimic 0.3's documented one, written with h5py alone (robomimic is needed only
to read it)::

    data                          attrs: total (steps in all), env_args (JSON: env_name, type 2
                                  = robomimic's gym env type, env_kwargs), berry_metadata (JSON:
                                  the Minari dataset's metadata: policy, seeds, command, ...),
                                  observation_parts (JSON: the ``obs`` keys that make up the env's
                                  observation, in its order)
    data/demo_K                   attrs: num_samples (N), seed, episode_hash, success,
                                  damage_free_success, shippable_success
    data/demo_K/actions           (N, 5) float64, the actions the env acted on
    data/demo_K/rewards           (N,) float64
    data/demo_K/dones             (N,) uint8: the env's terminations (a demo whose last step is
                                  not done ended at the time limit)
    data/demo_K/obs/<part>        (N, width) float32: the observation each action was taken on,
                                  one key per part of the env's observation mode, in its order
                                  (``state``, ``camera``, ``container_camera``, ...), and
                                  ``privileged`` (the 33-value privileged state at it) where the
                                  dataset has it
    data/demo_K/next_obs/<part>   the same at the observation that followed
    data/demo_K/teacher_closing   (N,) uint8, where the dataset has the oracle's closing flags
    mask/success, mask/damage_free, mask/shippable
                                  filter keys: the names of the demos with that outcome

Demo K is the dataset's episode K.  Joining the ``obs`` parts in their order gives the env's
observation back bit for bit; a Dict observation (``obs_mode="depth"``) is written key by key as
it is.  Arrays are gzip-compressed (HDF5's own filter, which robomimic reads as it reads any).
The file is written beside ``OUT`` and renamed to it once complete.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
from pathlib import Path

import numpy as np

from agents.datasets.reading import OUTCOMES, episode_metadata, open_dataset

GYM_ENV_TYPE = 2
"""robomimic's ``EnvType.GYM_TYPE``: the ``type`` in ``env_args`` of a Gymnasium env."""
MASKS = {"success": "success", "damage_free": "damage_free_success", "shippable": "shippable_success"}
"""robomimic filter key -> the episode outcome whose demos it lists."""
FORMATS = ("robomimic",)
"""The formats ``berry export`` writes."""


def observation_parts(env_id: str, env_kwargs: dict) -> list[tuple[str, int]]:
    """(name, width) of each flat part of the observation of ``env_id`` made with ``env_kwargs``,
    in the observation's order: the parts its ``obs_mode`` lists (``berry_env.envs.base.
    OBSERVATION_MODES``), then the task's extra values where the task has them."""
    import gymnasium as gym

    import berry_env  # noqa: F401  (registers the ids)
    from berry_env.envs.base import OBSERVATION_MODES, TASK_PART

    env = gym.make(env_id, **env_kwargs)
    try:
        base = env.unwrapped
        parts = [p for p in OBSERVATION_MODES[base.obs_mode] if not p.image]
        if base.task.extra_layout is not None:
            parts.append(TASK_PART)
        return [(p.name, int(p.space(base).shape[0])) for p in parts]
    finally:
        env.close()


def split_observations(observations, parts: list[tuple[str, int]]) -> dict:
    """``observations`` (steps x values, or a dict of arrays) as {part name: its columns}; a dict is
    returned as it is.  ValueError where the parts' widths do not add up to the observation's."""
    if isinstance(observations, dict):
        return dict(observations)
    width = sum(w for _, w in parts)
    if observations.shape[1] != width:
        raise ValueError(f"observations of {observations.shape[1]} values, the env's parts {parts} make {width}")
    out, start = {}, 0
    for name, w in parts:
        out[name] = observations[:, start:start + w]
        start += w
    return out


def _write(group, name: str, data) -> None:
    group.create_dataset(name, data=data, compression="gzip", shuffle=True)


def _write_demo(group, episode, meta: dict, parts) -> int:
    """One episode as robomimic's ``demo`` group ``group``; returns its steps."""
    n = len(episode.actions)
    group.attrs["num_samples"] = n
    for key in ("seed", "episode_hash", *OUTCOMES):
        group.attrs[key] = meta[key]
    _write(group, "actions", np.asarray(episode.actions))
    _write(group, "rewards", np.asarray(episode.rewards))
    _write(group, "dones", np.asarray(episode.terminations, dtype=np.uint8))
    observations = split_observations(episode.observations, parts)
    infos = episode.infos if isinstance(episode.infos, dict) else {}
    if "privileged" in infos:
        observations["privileged"] = np.asarray(infos["privileged"])
    obs, next_obs = group.create_group("obs"), group.create_group("next_obs")
    for key, values in observations.items():
        values = np.asarray(values)
        _write(obs, key, values[:n])
        _write(next_obs, key, values[1:n + 1])
    if "teacher_closing" in infos:
        _write(group, "teacher_closing", np.asarray(infos["teacher_closing"], dtype=np.uint8))
    return n


def export_robomimic(dataset: str | Path, out: str | Path, overwrite: bool = False) -> Path:
    """Write the dataset folder ``dataset`` (``berry collect``'s) to the HDF5 file ``out`` in
    robomimic's layout (the module docstring); returns ``out``.  ValueError where ``out`` exists
    and ``overwrite`` is off, or ``dataset`` is not a dataset."""
    import h5py

    out = Path(out)
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise ValueError(f"--out {str(out)!r} exists (pass --overwrite to replace it)")
    if out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a folder; give the HDF5 file to write")
    source = open_dataset(dataset)
    info = source.storage.metadata
    metas = episode_metadata(source)
    parts = observation_parts(info["env_id"], info.get("env_kwargs") or {})
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        with h5py.File(partial, "w") as fh:
            data = fh.create_group("data")
            total = 0
            names = []
            for k, (episode, meta) in enumerate(zip(source.iterate_episodes(), metas)):
                names.append(f"demo_{k}")
                total += _write_demo(data.create_group(names[-1]), episode, meta, parts)
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps({"env_name": info["env_id"], "type": GYM_ENV_TYPE,
                                                 "env_kwargs": info.get("env_kwargs") or {}})
            data.attrs["berry_metadata"] = json.dumps(info, default=str)
            data.attrs["observation_parts"] = json.dumps([name for name, _ in parts])
            mask = fh.create_group("mask")
            for key, outcome in MASKS.items():
                chosen = [name for name, meta in zip(names, metas) if meta[outcome]]
                mask.create_dataset(key, data=np.array(chosen, dtype="S"))
        os.replace(partial, out)
    finally:
        with contextlib.suppress(FileNotFoundError):
            partial.unlink()
    return out


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``berry export``'s arguments, on ``parser``."""
    parser.add_argument("dataset", metavar="DIR", help="a dataset folder written by berry collect")
    parser.add_argument("--out", required=True, metavar="FILE", help="the HDF5 file to write")
    parser.add_argument("--format", choices=FORMATS, default="robomimic", help="the layout (default robomimic)")
    parser.add_argument("--overwrite", action="store_true", help="replace --out")
    return parser


def run_command(args: argparse.Namespace) -> int:
    """``berry export`` with parsed ``args``."""
    out = export_robomimic(args.dataset, args.out, args.overwrite)
    print(f"wrote {out} (robomimic's HDF5 layout, {out.stat().st_size} bytes)")
    return 0


__all__ = ["FORMATS", "GYM_ENV_TYPE", "MASKS", "add_arguments", "export_robomimic", "observation_parts",
           "run_command", "split_observations"]
