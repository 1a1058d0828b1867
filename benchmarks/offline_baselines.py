"""The offline baselines trained from the shipped datasets beside the policies they are compared
with, on the same PickDense-v0 bench seeds: behaviour cloning through ``berry distill`` (round 0
from a dataset), d3rlpy's IQL through ``berry offline``, the paper's controller (first look and
both cameras), the camera student trained live by DAgger, and the oracle whose episodes the
datasets hold.  Every row is paired episode by episode with the controller and with the student.

    python benchmarks/offline_baselines.py [--episodes 100] [--seed 2000000] [--workers 2]
                                           [--rows KEY ...] [--out results/offline] [--json FILE]

The two offline models are the ones committed in ``results/offline/`` with the configs that
trained them (``configs/distill/bc_dense_cameras_from_dataset.yaml``,
``configs/offline/iql_dense_cameras.yaml``); ``--bc`` and ``--iql`` take others.  The IQL row needs
the ``offline`` extra (d3rlpy).  It writes ``offline.md`` and ``offline.json`` (every episode) to
``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.evaluation import evaluate, format_paired, markdown_table, paired_comparison  # noqa: E402

ENV_ID = "berry_env/PickDense-v0"
RESULTS = ROOT / "results" / "offline"
BC_MODEL = RESULTS / "bc_dense_cameras_from_dataset" / "model.zip"
"""``berry distill --config configs/distill/bc_dense_cameras_from_dataset.yaml``'s best model."""
IQL_MODEL = RESULTS / "iql_dense_cameras" / "model.d3"
"""``berry offline --config configs/offline/iql_dense_cameras.yaml``'s model."""
ROWS = ("baseline", "baseline-cameras", "student", "bc", "iql", "oracle")
"""The rows, in the table's order: ``--rows`` picks some of them."""
REFERENCES = ("baseline", "student")
"""The rows every row is paired with, where they run."""
LABELS = {
    "baseline": "the paper's controller, first look (baseline)",
    "baseline-cameras": "the paper's controller on both cameras (baseline-cameras)",
    "student": "camera student, DAgger (student_dense_cameras)",
    "bc": "behaviour cloning of the oracle's dataset (berry distill round 0)",
    "iql": "IQL on the oracle's and the controller's datasets (berry offline, d3rlpy)",
    "oracle": "oracle (privileged): the demonstrator",
}


def row_policies(bc: Path, iql: Path) -> dict:
    """Each row's ``evaluate`` arguments: the policy name, its options and the env kwargs it needs
    beyond those its policy spec names (a d3rlpy model names none: it checks the env's)."""
    return {
        "baseline": ("baseline", None, None),
        "baseline-cameras": ("baseline-cameras", None, None),
        "student": (str(ROOT / "agents" / "policies" / "student_dense_cameras.zip"), None, None),
        "bc": (str(bc), None, None),
        "iql": ("agents.inference.d3rlpy_policy:d3rlpy_policy", {"model": str(iql)}, {"obs_mode": "cameras"}),
        "oracle": ("oracle", None, None),
    }


def _shown(policy: str) -> str:
    """A policy name or path as the tables show it: a path inside the repository relative to it."""
    path = Path(policy)
    return str(path.relative_to(ROOT)) if path.is_absolute() and path.is_relative_to(ROOT) else policy


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rows", nargs="+", choices=ROWS, default=list(ROWS))
    parser.add_argument("--bc", type=Path, default=BC_MODEL)
    parser.add_argument("--iql", type=Path, default=IQL_MODEL)
    parser.add_argument("--out", type=Path, default=RESULTS, help="the folder of offline.md and offline.json")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    policies = row_policies(args.bc, args.iql)
    keys = [key for key in ROWS if key in args.rows]
    t0 = time.time()
    results = {}
    for key in keys:
        name, options, env_kwargs = policies[key]
        start = time.time()
        result = evaluate(name, ENV_ID, args.episodes, args.seed, args.workers, env_kwargs, progress=True,
                          policy_options=options)
        result["row"], result["label"], result["wall_s"] = key, LABELS[key], round(time.time() - start, 1)
        result["policy"] = _shown(name if options is None else options["model"])
        results[key] = result
    for key, result in results.items():
        result["paired"] = {}
        for ref in REFERENCES:
            if ref in results and ref != key:
                a, b = result["episodes_detail"], results[ref]["episodes_detail"]
                result["paired"][ref] = {"damage_free": paired_comparison(a, b),
                                         "shippable": paired_comparison(a, b, "shippable_success")}
    wall = time.time() - t0
    command = "python benchmarks/offline_baselines.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = [f"`{command.strip()}`: {ENV_ID}, {args.episodes} episodes per row, seeds {args.seed}.."
             f"{args.seed + args.episodes - 1} (the bench's), {wall:.0f} s wall time.", "",
             "| row | policy |", "|---|---|"]
    lines += [f"| {key} | {LABELS[key]} |" for key in results]
    lines += ["", markdown_table(list(results.values())), ""]
    header = "| row | damage-free | shippable |" + "".join(
        f" damage-free vs {ref} | shippable vs {ref} |" for ref in REFERENCES if ref in results)
    lines += [header, "|---|---:|---:|" + "---:|---:|" * sum(ref in results for ref in REFERENCES)]
    for key, result in results.items():
        cells = [key, f"{100 * result['damage_free_success_rate']:.1f} %",
                 f"{100 * result['shippable_success_rate']:.1f} %"]
        for ref in REFERENCES:
            if ref in results:
                pair = result["paired"].get(ref)
                cells += [format_paired(pair["damage_free"]) if pair else "-",
                          format_paired(pair["shippable"]) if pair else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "offline.md").write_text(text, encoding="utf-8")
    figures = {"command": command.strip(), "env_id": ENV_ID, "episodes": args.episodes, "seed": args.seed,
               "wall_s": round(wall, 1), "rows": list(results.values())}
    for path in (args.out / "offline.json", args.json):
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                json.dump(figures, fh, indent=1)
    print(f"wrote {args.out / 'offline.md'} and {args.out / 'offline.json'}")


if __name__ == "__main__":
    main()
