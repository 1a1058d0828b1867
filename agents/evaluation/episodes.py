"""Episodes of an evaluation: one episode's record, and a chunk of seeds run in one process (a
worker process's or a Ray task's share)."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import berry_env  # noqa: F401  (registers the ids)
from agents.inference.registry import PolicySpec, build_policy
from berry_env.fingerprint import run_fingerprinted


@dataclass
class EvaluationJob:
    """A chunk of an evaluation: the episodes of ``seeds`` of the policy ``spec`` describes on
    ``env_id``, made with ``env_kwargs``."""

    spec: PolicySpec
    env_id: str
    seeds: list[int]
    env_kwargs: dict


def run_episode(env, policy, seed: int) -> dict:
    """One episode with ``reset(seed=seed)``; returns its record, with ``episode_hash``: the
    ``berry_env.fingerprint`` digest of everything the episode produced (observations, actions,
    rewards, infos, the world's end state), equal on two machines exactly when the episode was."""
    if hasattr(policy, "seed"):
        policy.seed(seed)
    if hasattr(policy, "reset"):
        policy.reset(0)
    episode_hash, info, steps = run_fingerprinted(env, policy, seed)
    picked = int(info.get("berries_picked", 1 if info["target_cut"] else 0))
    picking_time = info.get("picking_time_s", info["sim_time_s"])
    return {
        "seed": seed,
        "success": bool(info["target_cut"] and info["target_in_container"] and not info["wrong_berries"]),
        "damage_free_success": bool(info["is_success"]),
        "shippable_success": bool(info["is_success"] and info.get("stem_in_spec") is True),
        "damaged": bool(info["damaged"]),
        "wrong": bool(info["wrong_berries"]),
        "stem_length_mm": info["stem_length_mm"],
        "sim_time_s": float(info["sim_time_s"]),
        "picked": picked,
        "time_per_berry_s": float(picking_time / picked) if picked else None,
        "total_time_per_berry_s": float(info["sim_time_s"] / picked) if picked else None,
        "steps": steps,
        "episode_hash": episode_hash,
    }


def split_seeds(seeds: list[int], chunks: int) -> list[list[int]]:
    """``seeds`` in ``chunks`` consecutive runs of near-equal length (the first ones one longer)."""
    return [[int(s) for s in chunk] for chunk in np.array_split(np.array(seeds), chunks) if chunk.size]


def run_chunk(job: EvaluationJob, on_episode=None, wrapper=None) -> list:
    """The records of one chunk of an evaluation (a worker process's or a Ray task's share), in
    one env and one policy built for it; ``on_episode(1)`` is called after each episode (a
    progress bar).  ``wrapper``: a gym wrapper class the env is put in, with ``watch(policy)``
    (called once the policy is built) and ``result(record)`` (what the chunk gives for an episode
    in place of its record), as ``agents.datasets.recording.EpisodeRecorder`` has."""
    env = gym.make(job.env_id, **job.env_kwargs)
    if wrapper is not None:
        env = wrapper(env)
    try:
        policy = build_policy(job.spec, env)
        if wrapper is not None:
            env.watch(policy)
        results = []
        for s in job.seeds:
            record = run_episode(env, policy, s)
            results.append(record if wrapper is None else env.result(record))
            if on_episode is not None:
                on_episode(1)
        return results
    finally:
        env.close()


__all__ = ["EvaluationJob", "run_chunk", "run_episode", "split_seeds"]
