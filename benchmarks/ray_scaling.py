"""Episodes per second of an evaluation on Ray against worker processes, with 1 and 2 CPUs.

    python benchmarks/ray_scaling.py [--policy baseline] [--env berry_env/PickDense-v0] [--episodes 40]
                                     [--seed 2000000] [--json out.json]

For each CPU count (1, 2) it runs the same evaluation (``agents.evaluation.evaluate``) in worker
processes (``workers=N``; one CPU: in this process) and as Ray tasks on a local Ray instance started
with ``num_cpus=N`` (its start-up, a few seconds, is timed apart), checks that every way gave the
same records, and reports episodes/s.  Needs the ``ray`` extra.
"""

from __future__ import annotations

import argparse
import json
import time


def measure(policy: str, env_id: str, episodes: int, seed: int) -> dict:
    import ray

    from agents.evaluation import evaluate

    rows, reference = [], None
    for cpus in (1, 2):
        t0 = time.perf_counter()
        local = evaluate(policy, env_id, episodes, seed, workers=cpus)
        local_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
        start_s = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            on_ray = evaluate(policy, env_id, episodes, seed, ray="auto")
            ray_s = time.perf_counter() - t0
        finally:
            ray.shutdown()
        reference = reference or local["episodes_detail"]
        same = local["episodes_detail"] == reference and on_ray["episodes_detail"] == reference
        rows.append({"cpus": cpus, "processes_episodes_per_s": episodes / local_s,
                     "ray_episodes_per_s": episodes / ray_s, "ray_start_s": start_s, "same_records": same})
    return {"policy": policy, "env_id": env_id, "episodes": episodes, "seed": seed, "rows": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="baseline")
    parser.add_argument("--env", default="berry_env/PickDense-v0")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = measure(args.policy, args.env, args.episodes, args.seed)
    print(f"`python benchmarks/ray_scaling.py --policy {args.policy} --env {args.env} --episodes {args.episodes}"
          f" --seed {args.seed}`: {time.perf_counter() - t0:.0f} s\n")
    print("| CPUs | worker processes [episodes/s] | Ray tasks [episodes/s] | Ray start [s] | same records |")
    print("|---:|---:|---:|---:|---|")
    base = result["rows"][0]
    for r in result["rows"]:
        print(f"| {r['cpus']} | {r['processes_episodes_per_s']:.2f} ({r['processes_episodes_per_s'] / base['processes_episodes_per_s']:.2f}x) "
              f"| {r['ray_episodes_per_s']:.2f} ({r['ray_episodes_per_s'] / base['ray_episodes_per_s']:.2f}x) "
              f"| {r['ray_start_s']:.1f} | {'yes' if r['same_records'] else 'NO'} |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1)
    return 0 if all(r["same_records"] for r in result["rows"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
