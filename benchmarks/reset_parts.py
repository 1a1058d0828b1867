"""Where a reset's time goes, stage by stage, for every berry_env id.

    python benchmarks/reset_parts.py [--env ID ...] [--resets 500] [--rounds 3] [--json out.json]

A reset draws the scene (``sample_scene``, NumPy), puts it into Bullet (``BerryWorld._recycle``:
the last episode's bodies parked, one collision pass and one step, ``restoreState``; then every
berry and leaf scaled, weighed and hung, and the gripper reset), has the camera detect the target
(``berry_env.perception.camera.detect``: its occlusion rays, and for Harvest-v0 one detection per
ripe berry) and takes the first IR sample (``IRSensorArray.sample``).  Each stage is timed by wrapping the function that does it (the
wrappers add about 1 us a call); "the rest" is the reset's own time less the stages (the env's
observation and info, the RNG seeding).  Each id is measured ``--rounds`` times, the ids taking
turns, and the table gives the median round of each figure.
"""

from __future__ import annotations

import argparse
import collections
import json
import time

import gymnasium as gym
import numpy as np

import berry_env
import berry_env.envs.base as env_base
import berry_env.perception.ir_array as ir_array
import berry_env.sim.world as world
import berry_env.tasks.base as task_base
import berry_env.tasks.harvest as harvest_task

STAGES = {
    "scene drawn (NumPy)": [(env_base, "sample_scene")],
    "Bullet: last episode cleared, state restored": [(world.BerryWorld, "_recycle")],
    "Bullet: berries placed": [(world, "place_berry")],
    "Bullet: leaves placed": [(world, "place_leaf")],
    "Bullet: gripper reset": [(world.GripperBody, "reset")],
    "camera detection (occlusion rays)": [(task_base, "detect"), (harvest_task, "detect")],
    "IR sample": [(ir_array.IRSensorArray, "sample")],
}


def _instrument(spent: dict) -> None:
    """Wrap every stage's function so that its time adds up in ``spent[stage]`` [s]; a stage called
    from inside another (the gripper's reset inside ``_recycle``) counts as part of that one."""
    depth = [0]
    for stage, places in STAGES.items():
        for owner, name in places:
            inner = getattr(owner, name)

            def timed(*args, _inner=inner, _stage=stage, **kwargs):
                if depth[0]:
                    return _inner(*args, **kwargs)
                depth[0] += 1
                t0 = time.perf_counter()
                try:
                    return _inner(*args, **kwargs)
                finally:
                    spent[_stage] += time.perf_counter() - t0
                    depth[0] -= 1

            setattr(owner, name, timed)


def measure(env_id: str, resets: int, seed: int, spent: dict) -> dict:
    """The mean reset time [ms] of ``env_id`` over ``resets`` seeded resets and each stage's share."""
    env = gym.make(env_id)
    try:
        w = env.unwrapped.world
        for s in range(20):  # warm-up: pools built, caches filled
            env.reset(seed=seed + 10**6 + s)
        spent.clear()
        bodies = [0, 0]
        t0 = time.perf_counter()
        for s in range(resets):
            env.reset(seed=seed + s)
            bodies[0] += len(w.berries)
            bodies[1] += len(w.leaves)
        total = (time.perf_counter() - t0) / resets * 1e3
    finally:
        env.close()
    parts = {stage: spent[stage] / resets * 1e3 for stage in STAGES}
    parts["the rest"] = total - sum(parts.values())
    return {"env_id": env_id, "reset_ms": total, "parts_ms": parts,
            "berries": bodies[0] / resets, "leaves": bodies[1] / resets}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", nargs="*", default=list(berry_env.ENV_IDS))
    parser.add_argument("--resets", type=int, default=500)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    spent: dict = collections.defaultdict(float)
    _instrument(spent)
    rounds = collections.defaultdict(list)
    t0 = time.time()
    for k in range(args.rounds):
        for env_id in args.env:
            rounds[env_id].append(measure(env_id, args.resets, args.seed + k * args.resets, spent))
    rows = []
    for env_id in args.env:
        runs = rounds[env_id]
        row = {"env_id": env_id, "reset_ms": float(np.median([r["reset_ms"] for r in runs])),
               "reset_ms_rounds": [r["reset_ms"] for r in runs],
               "parts_ms": {p: float(np.median([r["parts_ms"][p] for r in runs])) for p in runs[0]["parts_ms"]},
               "berries": runs[0]["berries"], "leaves": runs[0]["leaves"]}
        rows.append(row)
    print(f"`python benchmarks/reset_parts.py --resets {args.resets} --rounds {args.rounds}`: "
          f"{time.time() - t0:.0f} s; median of {args.rounds} rounds, ms per reset\n")
    parts = list(rows[0]["parts_ms"])
    print("| stage | " + " | ".join(r["env_id"].split("/")[1] for r in rows) + " |")
    print("|---|" + "---:|" * len(rows))
    print("| berries, leaves (mean) | " + " | ".join(f"{r['berries']:.1f}, {r['leaves']:.1f}" for r in rows) + " |")
    for p in parts:
        print(f"| {p} | " + " | ".join(f"{r['parts_ms'][p]:.3f}" for r in rows) + " |")
    print("| **reset** | " + " | ".join(f"**{r['reset_ms']:.3f}**" for r in rows) + " |")
    bullet = [sum(v for k, v in r["parts_ms"].items() if k.startswith("Bullet")) for r in rows]
    print("| of which Bullet's stages | " + " | ".join(f"{b:.3f}" for b in bullet) + " |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
