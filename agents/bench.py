"""``berry bench``: the paper's controller and the shipped learned policies on the three Pick
envs, on the same held-out seeds, as a Markdown table and a bar plot under ``results/``; with
them, as a reference and unless ``--no-oracle``, the privileged oracle (``berry_env/oracle.py``),
which reads the simulator's state: what perfect perception reaches, not a policy the device
could run.  Every row but the controller's is compared with the controller's episode by
episode (``paired_comparison``): a pick in a dense cluster is chaotic, so two rates on the same
seeds differ by a few points even when one policy is the other plus noise
(``benchmarks/outcome_noise.py``).

The seeds start at ``BENCH_SEED`` (2,000,000): far from the training seeds
(1000 and up) and from the EvalCallback's (900,000 and up), so no benchmark
episode was seen in training.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from agents.evaluation import evaluate, markdown_table, paired_comparison

BENCH_SEED = 2_000_000
PICK_ENVS = ("berry_env/PickIsolated-v0", "berry_env/PickCluster-v0", "berry_env/PickDense-v0")
POLICY_DIR = Path(__file__).resolve().parent / "policies"
ORACLE_ROW = "oracle (privileged)"
"""The bench's name for the oracle's rows: it reads the true poses of the target and its peduncle."""


def shipped_policies(policy_dir: Path = POLICY_DIR) -> list[Path]:
    """The SB3 zips shipped with the package (``agents/policies/*.zip``)."""
    return sorted(policy_dir.glob("*.zip"))


def run(episodes: int = 50, seed: int = BENCH_SEED, workers: int = 2, out: str | Path = "results/bench",
        policies: list[str] | None = None, oracle: bool = True) -> list[dict]:
    """Evaluate the baseline, ``policies`` (SB3 zips; default the shipped ones) and, with
    ``oracle``, the privileged oracle on every Pick env, seeds ``seed`` .. ``seed + episodes - 1``;
    write ``bench.md``, ``bench.json`` and ``bench.png`` under ``out`` and return the results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = ["baseline"] + [str(p) for p in (policies if policies is not None else shipped_policies())]
    names += ["oracle"] if oracle else []
    results = []
    t0 = time.time()
    for env_id in PICK_ENVS:
        baseline = None
        for name in names:
            r = evaluate(name, env_id, episodes, seed, workers, progress=True)
            r["policy"] = Path(name).stem if name.endswith(".zip") else ORACLE_ROW if name == "oracle" else name
            if name == "baseline":
                baseline = r
            else:  # episode by episode against the controller's run on the same seeds
                r["vs_baseline"] = paired_comparison(r["episodes_detail"], baseline["episodes_detail"])
            results.append(r)
    wall = time.time() - t0
    table = markdown_table(results)
    command = f"berry bench --episodes {episodes} --seed {seed} --workers {workers}" + ("" if oracle else " --no-oracle")
    header = (f"`{command}`: {episodes} episodes per env "
              f"and policy, seeds {seed}..{seed + episodes - 1} (held out from training), {wall:.0f} s wall time.\n\n")
    if len(names) > 1:  # the paired column is there
        header += ("The last column compares each policy with the controller episode by episode, damage-free: "
                   "+episodes only it picked / -episodes only the controller picked, and the exact McNemar "
                   "p-value of that split.\n\n")
    if oracle:
        header += (f"\"{ORACLE_ROW}\" is `berry_env/oracle.py`, which reads the true poses of the target and its "
                   "peduncle: a reference for what perfect perception reaches, not a policy the device could run.\n\n")
    (out / "bench.md").write_text(header + table + "\n")
    (out / "bench.json").write_text(json.dumps([{k: v for k, v in r.items() if k != "episodes_detail"}
                                                for r in results], indent=2))
    _plot(results, out / "bench.png")
    print(header + table)
    return results


def _plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    envs = list(dict.fromkeys(r["env_id"] for r in results))
    pols = list(dict.fromkeys(r["policy"] for r in results))
    width = 0.8 / len(pols)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for k, pol in enumerate(pols):
        rows = [next(r for r in results if r["env_id"] == e and r["policy"] == pol) for e in envs]
        vals = [r["damage_free_success_rate"] for r in rows]
        lo = [v - r["damage_free_success_ci95"][0] for v, r in zip(vals, rows)]
        hi = [r["damage_free_success_ci95"][1] - v for v, r in zip(vals, rows)]
        ax.bar(np.arange(len(envs)) + k * width, vals, width, yerr=[lo, hi], capsize=3, label=pol,
               hatch="//" if pol == ORACLE_ROW else None)  # a reference, not a device policy
    ax.set_xticks(np.arange(len(envs)) + width * (len(pols) - 1) / 2)
    ax.set_xticklabels([e.split("/")[1] for e in envs])
    ax.set_ylabel("damage-free success (95 % CI)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="berry bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=BENCH_SEED)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="results/bench")
    parser.add_argument("--policy", action="append", default=None,
                        help="an SB3 zip to bench (repeatable); default: the shipped agents/policies/*.zip")
    parser.add_argument("--no-oracle", action="store_true",
                        help="leave out the privileged oracle's reference rows")
    args = parser.parse_args(argv)
    run(args.episodes, args.seed, args.workers, args.out, args.policy, oracle=not args.no_oracle)
    return 0
