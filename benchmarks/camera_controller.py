"""How the paper's controller should use the camera stream: its damage-free rate on PickDense-v0
with the first look only (``baseline``) and on the stream (``baseline-camera``) with other ways
of fusing the detections, on validation seeds (3,000,000 and up: neither training, evaluation
nor benchmark seeds), each paired with the first-look controller.

    python benchmarks/camera_controller.py [--episodes 100] [--seed 3000000] [--workers 2] [--json out.json]

A variant sets ``camera_weight_power`` (a detection's weight is (1 - hidden fraction) ^ power) and
``camera_forgetting`` (the share of the older detections' weight dropped at each new one: 1 is
the latest detection alone).
"""

from __future__ import annotations

import argparse
import json
import time

from agents.evaluation import evaluate, format_paired, paired_comparison

ENV_ID = "berry_env/PickDense-v0"
VARIANTS = (
    ("the latest detection", {"camera_forgetting": 1.0}),
    ("mean of all detections", {"camera_weight_power": 0.0, "camera_forgetting": 0.0}),
    ("weights (1 - hidden)", {"camera_weight_power": 1.0, "camera_forgetting": 0.0}),
    ("weights (1 - hidden)^2", {"camera_weight_power": 2.0, "camera_forgetting": 0.0}),
    ("weights (1 - hidden)^4", {"camera_weight_power": 4.0, "camera_forgetting": 0.0}),
    ("weights (1 - hidden)^2, forgetting 0.3", {"camera_weight_power": 2.0, "camera_forgetting": 0.3}),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=3_000_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    t0 = time.time()
    base = evaluate("baseline", ENV_ID, args.episodes, args.seed, args.workers)
    rows = [{"variant": "first look only (baseline)", "overrides": {},
             "damage_free": sum(r["damage_free_success"] for r in base["episodes_detail"])}]
    for name, overrides in VARIANTS:
        r = evaluate("baseline-camera", ENV_ID, args.episodes, args.seed, args.workers, controller_overrides=overrides)
        rows.append({"variant": name, "overrides": overrides,
                     "damage_free": sum(e["damage_free_success"] for e in r["episodes_detail"]),
                     "vs_baseline": paired_comparison(r["episodes_detail"], base["episodes_detail"])})
    print(f"\n{ENV_ID}, seeds {args.seed}..{args.seed + args.episodes - 1}, {time.time() - t0:.0f} s\n")
    print("| controller | damage-free | vs first look, paired |")
    print("|---|---:|---:|")
    for row in rows:
        vs = row.get("vs_baseline")
        paired = format_paired(vs)
        print(f"| {row['variant']} | {row['damage_free']}/{args.episodes} = "
              f"{100.0 * row['damage_free'] / args.episodes:.1f} % | {paired} |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"episodes": args.episodes, "seed": args.seed, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
