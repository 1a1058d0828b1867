"""Reading two runs side by side and writing results: the exact paired comparison of two runs on
the same seeds, and the Markdown table and JSON file of a run's summary."""

from __future__ import annotations

import json

import numpy as np

from agents.evaluation.episodes import EvaluationJob, run_chunk
from agents.evaluation.stats import mcnemar_exact_p
from agents.inference.registry import resolve_policy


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


def markdown_table(results: list[dict]) -> str:
    """The results as a Markdown table: with the paired columns where the results carry them
    (``vs_baseline``, ``vs_baseline_shippable``, ``vs_cameras_baseline``: ``berry bench``'s)."""

    def fmt(stat, digits=1):
        return "-" if stat["mean"] is None else f"{stat['mean']:.{digits}f} +/- {stat['std']:.{digits}f}"

    paired = [(key, title) for key, title in PAIRED_COLUMNS if any(key in r for r in results)]
    lines = [
        "| env | policy | episodes | success [95 % CI] | damage-free success | shippable success [95 % CI] | damage "
        "| wrong berries | stem length [mm] | time per berry [s] |" + "".join(f" {title} |" for _, title in paired),
        "|---|---|---:|---|---:|---|---:|---:|---:|---:|" + "---:|" * len(paired),
    ]
    for r in results:
        lo, hi = r["success_ci95"]
        s_lo, s_hi = r["shippable_success_ci95"]
        lines.append(
            f"| {r['env_id']} | {r['policy']} | {r['episodes']} | {r['success_rate']:.1%} [{lo:.1%}, {hi:.1%}] "
            f"| {r['damage_free_success_rate']:.1%} | {r['shippable_success_rate']:.1%} [{s_lo:.1%}, {s_hi:.1%}] "
            f"| {r['damage_rate']:.1%} | {r['wrong_berry_rate']:.1%} "
            f"| {fmt(r['stem_length_mm'])} | {fmt(r['time_per_berry_s'], 2)} |"
            + "".join(f" {format_paired(r.get(key))} |" for key, _ in paired)
        )
    return "\n".join(lines)


PAIRED_COLUMNS = (("vs_baseline", "damage-free vs controller, paired"),
                  ("vs_baseline_shippable", "shippable vs controller, paired"),
                  ("vs_cameras_baseline", "damage-free vs baseline-cameras, paired"))
"""The paired columns of :func:`markdown_table`: a result's key and the column's title."""


def write_json(result, path: str) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=2)


def episodes_table(env_ids, policies, episodes: int, seed: int = 0) -> str:
    """A Markdown table of ``episodes`` episodes (seeds ``seed`` ...) of each policy name in
    ``policies`` on each env of ``env_ids``: the damage-free success rate and the mean simulated
    time of an episode [s].  It needs no statistics library (``berry episodes``, ``berry demo``)."""
    lines = ["| env | policy | episodes | success | mean sim time [s] |", "|---|---|---:|---:|---:|"]
    seeds = list(range(seed, seed + episodes))
    for env_id in env_ids:
        for name in policies:
            spec = resolve_policy(name)
            records = run_chunk(EvaluationJob(spec, env_id, seeds, spec.env_kwargs))
            wins = sum(r["damage_free_success"] for r in records)
            mean_time = float(np.mean([r["sim_time_s"] for r in records]))
            lines.append(f"| {env_id} | {name} | {episodes} | {wins / episodes:.0%} | {mean_time:.2f} |")
    return "\n".join(lines)


__all__ = ["episodes_table", "format_paired", "markdown_table", "paired_comparison", "write_json"]
