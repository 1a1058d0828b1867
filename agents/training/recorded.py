"""A recorded dataset (``berry collect``'s) as a student's training data: each episode's
observations stacked into the student's inputs by the same ``HistoryPolicy.stack`` that
``berry distill`` stacks a live episode's observations with, and its recorded actions as labels,
made as ``distill.collect`` makes the teacher's (``fitting.label_of``).

``berry distill`` with ``dataset:`` takes its round 0 from here (:func:`dataset_round`), and
``berry offline`` its transitions (:func:`stacked_episodes`).  For a dataset of the oracle, the
recorded actions are the teacher's labels: the oracle's own episodes, as ``distill.collect`` runs
them with ``beta = 1``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from agents.datasets.reading import episode_metadata, open_dataset, read_metadata
from agents.inference.history import HistoryPolicy
from agents.training.fitting import label_of


def student_inputs(observations: np.ndarray, history: int) -> np.ndarray:
    """The student's inputs along one episode's ``observations`` (in order, the reset's first): at
    each, the last ``history`` observations, oldest first, flat, as ``HistoryPolicy.stack`` gives
    them in a live episode (the episode's first observation repeated before there are enough)."""
    stacker = HistoryPolicy(None, history)
    stacker.reset()
    return np.array([stacker.stack(obs) for obs in observations])


def check_dataset(path: str | Path, env_ids: list[str], env_kwargs: dict, episodes: int,
                  where: str = "config") -> dict:
    """The metadata of the dataset ``path``, or ValueError naming what does not fit: no dataset
    there, observations that are not one array (``HistoryPolicy`` stacks arrays), an env that is not
    one of ``env_ids``, env kwargs other than ``env_kwargs`` (the student's input is the env's
    observation as made with them), or fewer than ``episodes`` episodes.  Reads JSON only."""
    meta = read_metadata(path)
    space = json.loads(meta["observation_space"]) if isinstance(meta.get("observation_space"), str) else {}
    if space.get("type") != "Box":
        raise ValueError(f"{where}: dataset {str(path)!r} has {space.get('type')} observations; a student stacks "
                         "Box observations (obs_mode other than depth)")
    if meta.get("env_id") not in env_ids:
        raise ValueError(f"{where}: dataset {str(path)!r} was recorded on {meta.get('env_id')!r}, not on one of "
                         f"{env_ids}")
    recorded = meta.get("env_kwargs") or {}
    if recorded != (env_kwargs or {}):
        raise ValueError(f"{where}: dataset {str(path)!r} was recorded with env_kwargs {recorded!r}, the config "
                         f"has {env_kwargs or {}!r}: the student's input is the env's observation made with them")
    if int(meta.get("total_episodes", 0)) < episodes:
        raise ValueError(f"{where}: dataset {str(path)!r} holds {meta.get('total_episodes')} episodes, fewer than "
                         f"the {episodes} asked for")
    return meta


def stacked_episodes(path: str | Path, history: int, episodes: int | None = None):
    """The first ``episodes`` episodes (all by default) of the dataset ``path``, one dict each, in
    order: ``inputs`` (N x history*obs, float32: :func:`student_inputs` at the N observations the
    actions were taken on), ``next_inputs`` (the same at the N observations that followed),
    ``labels`` (N x actions, float32: ``fitting.label_of`` of the recorded actions), ``rewards``,
    ``terminations``, ``truncations`` (N), ``teacher_closing`` (N bool; all False where the
    dataset has no ``infos["teacher_closing"]``) and ``meta`` (the episode's metadata)."""
    dataset = open_dataset(path)
    metas = episode_metadata(dataset, episodes)
    for episode, meta in zip(dataset.iterate_episodes(range(len(metas))), metas):
        stacked = student_inputs(episode.observations, history)
        n = len(episode.actions)
        closing = episode.infos.get("teacher_closing") if isinstance(episode.infos, dict) else None
        yield {
            "inputs": stacked[:n],
            "next_inputs": stacked[1:n + 1],
            "labels": np.array([label_of(a) for a in episode.actions]),
            "rewards": np.asarray(episode.rewards, dtype=np.float64),
            "terminations": np.asarray(episode.terminations, dtype=bool),
            "truncations": np.asarray(episode.truncations, dtype=bool),
            "teacher_closing": (np.asarray(closing, dtype=bool) if closing is not None
                                else np.zeros(n, dtype=bool)),
            "meta": meta,
        }


def dataset_round(path: str | Path, history: int, episodes: int, bar=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """A DAgger round's data from the first ``episodes`` episodes of the dataset ``path``, as
    ``distill.collect`` returns a live round's: (student inputs, labels, stats with ``episodes``,
    ``steps``, ``success`` (the share of episodes whose metadata says ``damage_free_success``: the
    env's ``info["is_success"]``, which ``collect`` counts) and ``teacher_closing``);
    ``bar.update(1)`` per episode."""
    inputs, labels, closing = [], [], []
    wins = 0
    for episode in stacked_episodes(path, history, episodes):
        inputs.append(episode["inputs"])
        labels.append(episode["labels"])
        closing.append(episode["teacher_closing"])
        wins += bool(episode["meta"]["damage_free_success"])
        if bar is not None:
            bar.update(1)
    x, y = np.concatenate(inputs), np.concatenate(labels)
    return x, y, {"episodes": episodes, "steps": len(y), "success": wins / episodes,
                  "teacher_closing": np.concatenate(closing)}


__all__ = ["check_dataset", "dataset_round", "stacked_episodes", "student_inputs"]
