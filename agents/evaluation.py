"""One evaluator for every policy: the paper's controller, random actions, the privileged
oracle, or a trained stable-baselines3 model, all through SB3's ``predict`` interface; a
policy is named as ``agents.registry`` names it (``make_policy``, re-exported here).

Episode k of an evaluation runs with ``reset(seed=seed + k)`` and a policy reset
for that episode (a random policy's action space is seeded with the same seed),
so episodes are independent and the results with W worker processes are the
same as with one.

Metrics (Pick envs; each episode picks one target):

* ``success_rate``: the target cut and in the container and no other berry cut or
  swallowed, damage allowed (the paper's "success counting damaged berries",
  Table III), with ``success_ci95``, its 95 % Wilson interval;
* ``damage_free_success_rate``: the same and nothing damaged (``info["is_success"]``);
* ``damage_rate``, ``wrong_berry_rate``: episodes with a damaged berry / with another
  berry cut or swallowed;
* ``stem_length_mm``: {mean, std} over the episodes whose target was cut;
* ``time_per_berry_s``: {mean, std} of simulated time per picked berry (an episode's
  sim time for a successful Pick episode; Harvest: picking time per berry).

Two runs on the same seeds are compared episode by episode with ``paired_comparison``
(``berry bench`` compares every policy with the controller so).
"""

from __future__ import annotations

import json
import multiprocessing as mp
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import berry_env  # noqa: F401  (registers the ids)
from agents.registry import make_policy, policy_env_kwargs
from agents.stats import mcnemar_exact_p, wilson_interval
from berry_env.fingerprint import run_fingerprinted


def paired_comparison(records: list[dict], reference: list[dict], key: str = "damage_free_success") -> dict:
    """Episode-by-episode comparison of two runs on the same seeds (their ``episodes_detail``):
    ``only_policy`` episodes that ``records`` got right by ``key`` and ``reference`` did not,
    ``only_reference`` the other way round, and ``p_value``, the exact two-sided McNemar test of that
    split (a binomial test of the discordant episodes at 1/2): the chance of a split at least as
    uneven if neither run were better.  ValueError if the runs' seeds differ."""
    seeds, ref_seeds = [r["seed"] for r in records], [r["seed"] for r in reference]
    if seeds != ref_seeds:
        raise ValueError(f"paired_comparison needs the same seeds in the same order, got {len(seeds)} episodes "
                         f"from seed {seeds[:1]} and {len(ref_seeds)} from seed {ref_seeds[:1]}")
    only = sum(1 for a, b in zip(records, reference) if a[key] and not b[key])
    only_ref = sum(1 for a, b in zip(records, reference) if b[key] and not a[key])
    return {"key": key, "only_policy": only, "only_reference": only_ref, "p_value": mcnemar_exact_p(only, only_ref)}


def format_paired(comparison: dict | None) -> str:
    """A :func:`paired_comparison` as the tables print it: ``+only / -only_reference (p = ...)``, or
    ``-`` for None."""
    if comparison is None:
        return "-"
    return f"+{comparison['only_policy']} / -{comparison['only_reference']} (p = {comparison['p_value']:.2g})"



@dataclass
class EvaluationJob:
    """A chunk of an evaluation: the episodes of ``seeds`` of ``policy`` on ``env_id``."""

    policy: str
    env_id: str
    seeds: list[int]
    env_kwargs: dict
    controller_overrides: dict
    policy_options: dict = field(default_factory=dict)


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


def run_chunk(job: EvaluationJob) -> list[dict]:
    """The records of one chunk of an evaluation (a worker process's or a Ray task's share)."""
    env = gym.make(job.env_id, **job.env_kwargs)
    try:
        policy = make_policy(job.policy, env, controller_overrides=job.controller_overrides or None,
                             **job.policy_options)
        return [run_episode(env, policy, s) for s in job.seeds]
    finally:
        env.close()


def summarise(records: list[dict], env_id: str, policy: str, seed: int) -> dict:
    n = len(records)
    wins = sum(r["success"] for r in records)
    stems = [r["stem_length_mm"] for r in records if r["stem_length_mm"] is not None]
    times = [r["time_per_berry_s"] for r in records if r["success"] and r["time_per_berry_s"] is not None]

    def stats(values):
        return {"mean": float(np.mean(values)), "std": float(np.std(values))} if values else {"mean": None, "std": None}

    return {
        "env_id": env_id,
        "policy": policy,
        "episodes": n,
        "seed": seed,
        "success_rate": wins / n if n else 0.0,
        "success_ci95": wilson_interval(wins, n),
        "damage_free_success_rate": sum(r["damage_free_success"] for r in records) / n if n else 0.0,
        "damage_free_success_ci95": wilson_interval(sum(r["damage_free_success"] for r in records), n),
        "damage_rate": sum(r["damaged"] for r in records) / n if n else 0.0,
        "wrong_berry_rate": sum(r["wrong"] for r in records) / n if n else 0.0,
        "stem_length_mm": stats(stems),
        "time_per_berry_s": stats(times),
        "episodes_detail": records,
    }


def evaluate(policy: str, env_id: str, episodes: int, seed: int = 0, workers: int = 1,
             env_kwargs: dict | None = None, progress: bool = False, controller_overrides: dict | None = None,
             ray: str | None = None, policy_options: dict | None = None) -> dict:
    """Run ``policy`` for ``episodes`` episodes (seeds seed .. seed + episodes - 1) and summarise:
    in this process (``workers=1``), in ``workers`` worker processes, or, with ``ray`` (a Ray
    address, ``"auto"`` or ``"local"``: ``agents.ray_eval``), as Ray tasks over a cluster's CPUs.
    The records are the same every way."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    env_kwargs = {**policy_env_kwargs(policy), **(env_kwargs or {})}  # what the policy needs, then the caller's
    seeds = list(range(seed, seed + episodes))
    bar = _progress(episodes) if progress else None
    records: list[dict] = []
    if ray is not None:
        from agents import ray_eval
        from agents.registry import check_policy_name

        check_policy_name(policy)

        def make_jobs(cpus: int) -> list[EvaluationJob]:
            chunks = split_seeds(seeds, ray_eval.chunk_count(len(seeds), cpus))
            return [EvaluationJob(policy, env_id, chunk, env_kwargs, dict(controller_overrides or {}),
                                  dict(policy_options or {}))
                    for chunk in chunks]

        records, _ = ray_eval.run_on_ray(make_jobs, ray, on_done=(lambda r: bar.update(len(r))) if bar else None)
    elif workers == 1:
        env = gym.make(env_id, **env_kwargs)
        try:
            pol = make_policy(policy, env, controller_overrides=controller_overrides or None, **(policy_options or {}))
            for s in seeds:
                records.append(run_episode(env, pol, s))
                if bar:
                    bar.update(1)
        finally:
            env.close()
    else:
        jobs = [EvaluationJob(policy, env_id, chunk, env_kwargs, dict(controller_overrides or {}),
                              dict(policy_options or {}))
                for chunk in split_seeds(seeds, min(len(seeds), workers * 4))]
        ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        with ctx.Pool(workers) as pool:
            for chunk in pool.imap(run_chunk, jobs):
                records.extend(chunk)
                if bar:
                    bar.update(len(chunk))
    if bar:
        bar.close()
    records.sort(key=lambda r: r["seed"])
    return summarise(records, env_id, policy, seed)


def _progress(total: int):
    try:
        from tqdm import tqdm

        return tqdm(total=total, unit="episode", leave=False)
    except ImportError:  # pragma: no cover - tqdm is in the train extra
        return None


def markdown_table(results: list[dict]) -> str:
    """The results as a Markdown table."""

    def fmt(stat, digits=1):
        return "-" if stat["mean"] is None else f"{stat['mean']:.{digits}f} +/- {stat['std']:.{digits}f}"

    paired = any("vs_baseline" in r for r in results)
    paired_camera = any("vs_camera_baseline" in r for r in results)

    def vs(r, key="vs_baseline"):
        return format_paired(r.get(key))

    lines = [
        "| env | policy | episodes | success [95 % CI] | damage-free success | damage | wrong berries | stem length [mm] | time per berry [s] |"
        + (" damage-free vs controller, paired |" if paired else "")
        + (" vs baseline-camera, paired |" if paired_camera else ""),
        "|---|---|---:|---|---:|---:|---:|---:|---:|" + ("---:|" if paired else "") + ("---:|" if paired_camera else ""),
    ]
    for r in results:
        lo, hi = r["success_ci95"]
        lines.append(
            f"| {r['env_id']} | {r['policy']} | {r['episodes']} | {r['success_rate']:.1%} [{lo:.1%}, {hi:.1%}] "
            f"| {r['damage_free_success_rate']:.1%} | {r['damage_rate']:.1%} | {r['wrong_berry_rate']:.1%} "
            f"| {fmt(r['stem_length_mm'])} | {fmt(r['time_per_berry_s'], 2)} |" + (f" {vs(r)} |" if paired else "")
            + (f" {vs(r, 'vs_camera_baseline')} |" if paired_camera else "")
        )
    return "\n".join(lines)


def write_json(result, path: str) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=2)
