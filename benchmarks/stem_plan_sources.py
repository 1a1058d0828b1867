"""Where the stem move could take the calyx's height from: the stems each source would have left on
the same episodes of a policy that ends with the paper's stem move (Eq. 11-13).

    python benchmarks/stem_plan_sources.py [--policy NAME] [--env ID ...] [--episodes 200]
                                           [--seed 3000000] [--workers 2] [--json out.json]

The policy (by default the shipped camera student, handed over to the paper's alignment and cut as
its config says; ``baseline-cameras`` or any ``berry eval`` name whose last phase is the paper's
controller works too) runs the episodes on ``obs_mode="cameras"``.  At the step its controller
starts the stem move the record holds what the move is planned from: the last IR section estimate
(D_sec, Eq. 9, at height l_SG over the finger joints, Eq. 11) and the D_max the move takes; the
container camera's latest detection of the shoulder (its height over the joints and its age); the
widest valid IR section estimate before the move; and, at the cut, how far the gripper moved
against the move's plan.

For each source of the calyx's height over the joints the record then gives the stem it would
have left, had the move been planned from it and gone as the real one did (the real stem plus the
difference of the two planned heights; the rest of the stem's error, the motion's and the
berry's, is the same):

* ``ir_below_shoulder``: the paper's plan, the section below the shoulder (Eq. 12-13); the stem
  the episode left;
* ``ir_nearer_bottom_view``: of the two sections of diameter D_sec on the shape model, below and
  above the shoulder, the one whose shoulder lies nearer the container camera's (below it where
  that camera has no detection younger than ``BOTTOM_VIEW_MAX_AGE_S``);
* ``bottom_view``: the container camera's shoulder height plus the shape model's shoulder depth;
* ``mean_of_both``: the mean of the paper's plan and the bottom view's;
* ``ir_widest_section_d_max``: the paper's plan with D_max the widest IR section seen;
* ``exact_plan``: the wanted stem plus the move's own error (where it stopped against where it was
  planned to): what a plan from the true calyx would leave, for reference.

A pick the policy cut itself, without the stem move, keeps its stem under every source.  The
report gives, for each env, the damage-free picks, how many came through the stem move and, for
each source, how many of them would have been shippable (``stem_spec_mm``, 5-15 mm).  The
default seeds are validation seeds (3,000,000+), neither training nor bench seeds.  Every source
reads only the observation; the stems and outcomes are the env's ``info``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import berry_env  # noqa: F401  (registers the ids)
from agents.evaluation import split_seeds
from agents.inference.registry import make_policy
from baselines.paper_controller import Phase, clip_d_max, detected_d_max, recent_bottom_view
from berry_env.berry.shape import BerryShape
from berry_env.observation import decode_container_camera, decode_observation
from berry_env.perception.stem_length import stem_offset_z
from berry_env.units import mm, to_mm

VALIDATION_SEED = 3_000_000
"""The first validation seed (neither training, held-out evaluation nor bench seeds)."""
DEFAULT_POLICY = "agents/policies/student_dense_cameras.zip"
"""The shipped camera student, handed over to the paper's alignment and cut."""
SOURCES = ("ir_below_shoulder", "ir_nearer_bottom_view", "bottom_view", "mean_of_both",
           "ir_widest_section_d_max", "exact_plan")
"""The sources of the calyx's height the report compares (the module docstring says each)."""


def _controller(policy):
    """The ``PaperController`` that ends ``policy``'s episodes (the policy itself, or a hand-over's)."""
    return getattr(policy, "controller", policy)


def calyx_heights(d_sec: float, l_sg: float, d_max: float, view_shoulder: float | None,
                  widest: float | None) -> dict:
    """[m] the calyx's height over the finger joints by each source but ``exact_plan``, from the
    section D_sec [m] at l_SG [m] (Eq. 9, 11), the stem move's D_max [m], the container camera's
    shoulder height over the joints [m] (None without a recent detection) and the widest IR
    section [m] (None if none)."""
    shape = BerryShape(d_max)
    below = shape.depth_of_section(d_sec)  # Eq. 12: depth of the section under the calyx plane
    paper = l_sg + below
    out = {"ir_below_shoulder": paper}
    above = 2.0 * shape.shoulder_depth - below if d_sec > shape.cal_diameter else below  # the cap's other side
    if view_shoulder is None:
        out["ir_nearer_bottom_view"] = paper
        out["bottom_view"] = paper
    else:
        shoulder_below, shoulder_above = l_sg + below - shape.shoulder_depth, l_sg + above - shape.shoulder_depth
        nearer_above = abs(shoulder_above - view_shoulder) < abs(shoulder_below - view_shoulder)
        out["ir_nearer_bottom_view"] = l_sg + (above if nearer_above else below)
        out["bottom_view"] = view_shoulder + shape.shoulder_depth
    out["mean_of_both"] = 0.5 * (out["ir_below_shoulder"] + out["bottom_view"])
    out["ir_widest_section_d_max"] = l_sg + BerryShape(clip_d_max(widest)).depth_of_section(d_sec) if widest else paper
    return out


def _episode(env, policy, seed: int) -> dict | None:
    """One episode; its record, or None if the target was not cut."""
    ctl = _controller(policy)
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset(0)
    if hasattr(policy, "seed"):
        policy.seed(seed)
    plan = widest = moved = None  # [m] and [m] below; mm only in the record
    while True:
        obs = np.asarray(obs, dtype=np.float64)
        decoded = decode_observation(obs, ctl.ir_spec, ctl.geometry)
        disp_z = float(decoded["displacement"][2])
        est, _, _ = ctl.sense(obs)
        if est.valid and plan is None:
            widest = max(widest or 0.0, float(est.diameter))
        before = ctl.phase(0)
        action, _ = policy.predict(obs, deterministic=True)
        section = ctl.stem_plan_section(0)
        if ctl.phase(0) == Phase.STEM and before != Phase.STEM and plan is None and section is not None:
            d_sec, l_sg = section
            d_max = ctl.stem_d_max(obs, detected_d_max(decoded))
            view = recent_bottom_view(obs)
            plan = {"d_sec": d_sec, "l_sg": l_sg, "d_max": d_max, "widest": widest, "start_z": disp_z,
                    "view_age_s": float(decode_container_camera(obs)["age"]),
                    "view_shoulder": None if view is None else -float(view["displacement"][2]),
                    "move": stem_offset_z(mm(ctl.config.stem_length_mm), d_sec, l_sg, d_max, ctl.geometry)}
        if action[4] > 0.5 and plan is not None and moved is None:
            moved = disp_z - plan["start_z"]
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    if not info["target_cut"]:
        return None
    stem = float(info["stem_length_mm"])
    record = {"seed": seed, "damage_free": bool(info["is_success"]), "stem_length_mm": stem,
              "stem_in_spec": bool(info["stem_in_spec"]), "stem_move": plan is not None}
    if plan is None:  # the policy cut without the stem move: every source leaves its stem
        return {**record, "stems_mm": {k: stem for k in SOURCES}}
    heights = calyx_heights(plan["d_sec"], plan["l_sg"], plan["d_max"], plan["view_shoulder"], plan["widest"])
    stems = {k: stem + to_mm(h - heights["ir_below_shoulder"]) for k, h in heights.items()}
    moved = plan["move"] if moved is None else moved
    stems["exact_plan"] = ctl.config.stem_length_mm + to_mm(moved - plan["move"])
    return {**record, "moved_mm": to_mm(moved), "d_sec_mm": to_mm(plan["d_sec"]), "l_sg_mm": to_mm(plan["l_sg"]),
            "d_max_mm": to_mm(plan["d_max"]), "view_age_s": plan["view_age_s"],
            "widest_section_mm": to_mm(plan["widest"] or 0.0),
            "view_shoulder_mm": None if plan["view_shoulder"] is None else to_mm(plan["view_shoulder"]),
            "planned_move_mm": to_mm(plan["move"]), "stems_mm": stems}


def _run(job: tuple) -> list[dict]:
    policy_name, env_id, seeds = job
    env = gym.make(env_id, obs_mode="cameras")
    try:
        policy = make_policy(policy_name, env)
        return [r for r in (_episode(env, policy, s) for s in seeds) if r is not None]
    finally:
        env.close()


def shippable_counts(records: list[dict], low_mm: float = 5.0, high_mm: float = 15.0) -> dict:
    """For each source, how many damage-free picks of ``records`` would have had a stem in
    [``low_mm``, ``high_mm``]."""
    picks = [r for r in records if r["damage_free"]]
    return {k: sum(low_mm <= r["stems_mm"][k] <= high_mm for r in picks) for k in SOURCES}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default=DEFAULT_POLICY)
    parser.add_argument("--env", nargs="+", default=["berry_env/PickDense-v0"])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    t0 = time.time()
    seeds = list(range(args.seed, args.seed + args.episodes))
    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    out = {"policy": args.policy, "episodes": args.episodes, "seed": args.seed, "envs": {}}
    lines = ["| env | damage-free picks | through the stem move | " + " | ".join(SOURCES) + " |",
             "|---|---:|---:|" + "---:|" * len(SOURCES)]
    for env_id in args.env:
        jobs = [(args.policy, env_id, chunk) for chunk in split_seeds(seeds, max(1, args.workers * 4))]
        with ctx.Pool(args.workers) as pool:
            records = [r for chunk in pool.map(_run, jobs) for r in chunk]
        counts = shippable_counts(records)
        picks = sum(r["damage_free"] for r in records)
        moved = sum(r["damage_free"] and r["stem_move"] for r in records)
        out["envs"][env_id] = {"damage_free_picks": picks, "through_the_stem_move": moved, "shippable": counts,
                               "records": records}
        lines.append(f"| {env_id.split('/')[1]} | {picks} | {moved} | "
                     + " | ".join(f"{counts[k]} ({counts[k] / picks:.0%})" if picks else "-" for k in SOURCES) + " |")
    print(f"{args.policy}, {args.episodes} episodes per env from seed {args.seed} ({time.time() - t0:.0f} s): "
          "of its damage-free picks, how many would have had a shippable stem (5-15 mm) with the stem move "
          "planned from each source of the calyx's height:\n")
    print("\n".join(lines))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
