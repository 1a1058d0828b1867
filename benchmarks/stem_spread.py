"""Why the paper's controller leaves stems of other lengths in a cluster than on an isolated berry:
each picked episode's stem error with what happened when the controller set its stem move.

    python benchmarks/stem_spread.py [--env ID ...] [--episodes 200] [--seed 3000000] [--workers 2]
                                     [--env-kwargs JSON] [--json out.json]

The controller (``baseline``, the paper's search, alignment and stem move, Eq. 10-13) runs the
episodes.  For each episode whose target it cut, the record holds the stem left [mm], its error
against the scene's shippable stem (``stem_spec_mm``, 5-15 mm), and what the episode looked like
at the step the controller started its stem move (Eq. 11-13 from its last IR section estimate and
the camera's D_max) and at its cut, from the simulator (for analysis only: the controller sees
none of it):

* ``beam_off_target``: one of the three IR beams met a body other than the target
  (``BerryWorld.ir_beam_berries``): the section estimate the stem move uses is of something else;
* ``align_timeout``: the alignment ran out of time (``align_timeout_s``) instead of reaching the
  1.5 mm threshold;
* ``neighbour_in_ring``: another berry was inside the finger ring at the cut;
* ``tilt_deg``: the target's inclination to its stem (the paper: "large errors from inclined
  berries", Fig. 12);
* ``d_max_error_mm``: the camera's detected D_max minus the true one.

The report gives, for each env, the stems' mean and spread and the share in spec, and the same for
the episodes in each of the groups (a beam off the target, a timed-out alignment, a neighbour in
the ring, a tilt over ``TILT_DEG``, a D_max error over ``D_MAX_ERROR_MM``) and for the episodes in
none of them.  The default seeds are validation seeds (3,000,000+), neither training nor bench
seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import berry_env  # noqa: F401  (registers the ids)
from agents.evaluation import split_seeds
from agents.inference.registry import make_policy
from baselines.paper_controller import Phase
from berry_env.tasks.pick import inside_ring_all

VALIDATION_SEED = 3_000_000
"""The first validation seed (neither training, held-out evaluation nor bench seeds)."""
TILT_DEG = 10.0
"""[deg] a target inclined by more than this counts as tilted (ours: the upper third of the Pick
scenes' 0-15 deg ``berry_tilt_deg``)."""
D_MAX_ERROR_MM = 3.0
"""[mm] a detected D_max off by more than this counts as misread (ours: about the camera's
detection error on an unoccluded berry, ``diameter_sigma_mm``, twice over)."""
GROUPS = ("beam_off_target", "align_timeout", "neighbour_in_ring", "tilted", "d_max_misread")
"""The report's groups of episodes, each a condition of the record (an episode may be in several)."""


def _episode(env, ctl, seed: int) -> dict | None:
    """One episode of the controller; its record, or None if the target was not cut."""
    world = env.unwrapped.world
    obs, _ = env.reset(seed=seed)
    ctl.reset(0)
    align_steps = 0
    at_stem = at_cut = None
    dt = env.unwrapped.dt
    while True:
        before = ctl.phase(0)
        action, _ = ctl.predict(obs)
        after = ctl.phase(0)
        if after == Phase.ALIGN:
            align_steps += 1
        if before == Phase.ALIGN and after == Phase.STEM:
            at_stem = {"beams": world.ir_beam_berries(), "align_timeout": align_steps * dt > ctl.config.align_timeout_s}
        if action[4] > 0.5 and at_cut is None:
            at_cut = {"neighbour_in_ring": bool(inside_ring_all(world)[1:].any())}
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    if not info["target_cut"]:
        return None
    target = world.scene.berries[0]
    detected = env.unwrapped.task.detection.shoulder_diameter
    return {
        "seed": seed,
        "stem_length_mm": info["stem_length_mm"],
        "stem_error_mm": info["stem_error_mm"],
        "stem_in_spec": info["stem_in_spec"],
        "damage_free": bool(info["is_success"]),
        "stem_moved": at_stem is not None,
        "beam_off_target": bool(at_stem and any(b != 0 for b in at_stem["beams"])),
        "align_timeout": bool(at_stem and at_stem["align_timeout"]),
        "neighbour_in_ring": bool(at_cut and at_cut["neighbour_in_ring"]),
        "tilt_deg": math.degrees(target.tilt),
        "d_max_error_mm": (detected - target.shoulder_diameter) * 1000.0,
    }


def _run(job: tuple) -> list[dict]:
    env_id, env_kwargs, seeds = job
    env = gym.make(env_id, **env_kwargs)
    try:
        ctl = make_policy("baseline", env)
        return [r for r in (_episode(env, ctl, s) for s in seeds) if r is not None]
    finally:
        env.close()


def in_group(record: dict, group: str) -> bool:
    """Whether an episode's record is in one of ``GROUPS``."""
    if group == "tilted":
        return record["tilt_deg"] > TILT_DEG
    if group == "d_max_misread":
        return abs(record["d_max_error_mm"]) > D_MAX_ERROR_MM
    return bool(record[group])


def summary(records: list[dict]) -> dict:
    """Stem mean and spread [mm], the share in spec and the count, of ``records``."""
    stems = [r["stem_length_mm"] for r in records]
    return {"episodes": len(records), "mean_mm": float(np.mean(stems)) if stems else None,
            "std_mm": float(np.std(stems)) if stems else None,
            "in_spec": sum(r["stem_in_spec"] for r in records) / len(records) if records else None}


def correlations(records: list[dict]) -> dict:
    """The correlation (Pearson's r) of the stems left with the D_max error and with the tilt."""
    stems = np.array([r["stem_length_mm"] for r in records])
    out = {}
    for key in ("d_max_error_mm", "tilt_deg"):
        values = np.array([r[key] for r in records])
        out[key] = float(np.corrcoef(stems, values)[0, 1]) if len(records) > 2 and values.std() > 0 else None
    return out


def report(env_id: str, records: list[dict]) -> tuple[str, dict]:
    """The Markdown rows of one env, and its figures."""
    rows = {"all cut": summary(records)}
    for group in GROUPS:
        rows[group] = summary([r for r in records if in_group(r, group)])
    rows["none of these"] = summary([r for r in records if not any(in_group(r, g) for g in GROUPS)])
    lines = []
    for name, s in rows.items():
        stem = "-" if s["mean_mm"] is None else f"{s['mean_mm']:.1f} +/- {s['std_mm']:.1f}"
        share = "-" if s["in_spec"] is None else f"{s['in_spec']:.0%}"
        lines.append(f"| {env_id.split('/')[1]} | {name} | {s['episodes']} | {stem} | {share} |")
    return "\n".join(lines), rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", nargs="+", default=["berry_env/PickIsolated-v0", "berry_env/PickDense-v0"])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--env-kwargs", type=json.loads, default={},
                        help='gym.make kwargs of every env, e.g. \'{"diameter_occlusion_sigma_mm": 0}\'')
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    t0 = time.time()
    seeds = list(range(args.seed, args.seed + args.episodes))
    out = {"episodes": args.episodes, "seed": args.seed, "env_kwargs": args.env_kwargs, "envs": {}}
    lines = ["| env | group | episodes | stem [mm] | in spec (5-15 mm) |",
             "|---|---|---:|---:|---:|"]
    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    notes = []
    for env_id in args.env:
        jobs = [(env_id, args.env_kwargs, chunk) for chunk in split_seeds(seeds, max(1, args.workers * 4))]
        with ctx.Pool(args.workers) as pool:
            records = [r for chunk in pool.map(_run, jobs) for r in chunk]
        text, rows = report(env_id, records)
        lines.append(text)
        corr = correlations(records)
        out["envs"][env_id] = {"groups": rows, "correlations": corr, "records": records}
        notes.append(f"{env_id.split('/')[1]}: the stem's correlation with the D_max error r = "
                     + ", with the tilt r = ".join("-" if corr[k] is None else f"{corr[k]:.2f}"
                                                   for k in ("d_max_error_mm", "tilt_deg")))
    print(f"The paper's controller, {args.episodes} episodes per env from seed {args.seed}"
          + (f", gym.make kwargs {json.dumps(args.env_kwargs)}" if args.env_kwargs else "") + " "
          f"({time.time() - t0:.0f} s); stems of the episodes whose target was cut, by what happened "
          "at the stem move and the cut (an episode may be in several groups):\n")
    print("\n".join(lines))
    print("\n" + "\n".join(notes))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
