"""How far a meaningless change moves a scripted policy's damage-free rate on the bench seeds,
and how large residual policies' corrections are: the yardstick for reading the differences
between policies in ``berry bench``.

    python benchmarks/outcome_noise.py [--env ID] [--episodes 200] [--seed 2000000] [--sigma 0.0175]
                                       [--noise-seeds 3] [--workers 2] [--json out.json]
                                       [--base controller|oracle] [--scale 0.3] [--measure PATH ...]

In a dense cluster a pick is chaotic: a correction far below anything the device could resolve
sends the gripper past a neighbour on the other side, and the episode ends otherwise.  So the
base (``--base``: the paper's controller, the default, or the privileged oracle) is run

* as it is;
* through the residual path (``agents.inference.residual.ResidualAgent`` on that base, scale ``--scale``,
  default ``RESIDUAL_SCALE``) with a zero correction: the path itself must change nothing;
* with a correction of seeded Gaussian noise, std ``--sigma`` of the correction range on each
  axis, one run per noise seed (the noise of episode k comes from (noise seed, its env seed), so
  the result does not depend on how episodes are split over workers);

each compared with the plain base episode by episode (``paired_comparison``).  Then the
corrections of the mount's motion by the residual models ``--measure`` (default: every residual
policy in the repository on that base, shipped or a test policy: ``cpu_variants.policy_zips``) are measured over ``--measure-episodes`` of the same episodes: the
mean absolute correction, as a share of its range and in mm/s.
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
from agents.inference.algorithms import model_config
from agents.evaluation.bench import BENCH_SEED
from agents.evaluation import format_paired, paired_comparison, run_episode
from agents.inference.registry import build_policy, make_policy, resolve_policy
from agents.inference.residual import RESIDUAL_DIMS, ResidualAgent

RESIDUAL_SCALE = 0.3
"""[-] correction scale of the perturbed runs: the residual policies' ``residual_scale``."""

DEFAULT_SIGMA = 0.0175
"""[-] default noise std per axis, as a share of the correction range: Gaussian noise of this std
has a mean absolute value of 0.014, the TQC residual's mean correction (measured)."""


class _Noise:
    """A stand-in for a trained model: seeded Gaussian corrections of std ``sigma``."""

    def __init__(self, sigma: float) -> None:
        self.sigma = sigma
        self.rng = np.random.default_rng(0)

    def predict(self, observation, deterministic: bool = True):
        return self.rng.normal(0.0, self.sigma, RESIDUAL_DIMS).astype(np.float32), None


class PerturbedBase:
    """A residual base (``base``: ``agents.inference.residual.RESIDUAL_BASES``) through the residual path at
    ``scale`` with noise of std ``sigma`` as the correction (``sigma`` 0: no correction), its noise
    seeded per episode from (``noise_seed``, env seed)."""

    def __init__(self, env, sigma: float, noise_seed: int, base: str = "controller",
                 scale: float = RESIDUAL_SCALE) -> None:
        self._noise = _Noise(sigma)
        self._agent = ResidualAgent(self._noise, env, scale, base=base)
        self.noise_seed = noise_seed

    def seed(self, seed: int) -> None:
        self._noise.rng = np.random.default_rng([self.noise_seed, seed])

    def reset(self, index: int = 0) -> None:
        self._agent.reset(index)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self._agent.predict(observation, state, episode_start, deterministic)


BASE_POLICIES = {"controller": "baseline", "oracle": "oracle"}
"""The registered policy name of each residual base, run plain."""
BASE_NAMES = {"controller": ("the paper's controller", "the controller"), "oracle": ("the oracle", "the oracle")}
"""How each base is named in the table: its run's row, and the paired column's header."""


def _run(job: tuple) -> list[dict]:
    """One run: ``(env_id, seeds, sigma, noise_seed, base, scale)``, sigma None for the plain base."""
    env_id, seeds, sigma, noise_seed, base, scale = job
    env = gym.make(env_id)
    try:
        policy = (make_policy(BASE_POLICIES[base], env) if sigma is None
                  else PerturbedBase(env, sigma, noise_seed, base, scale))
        return [run_episode(env, policy, s) for s in seeds]
    finally:
        env.close()


def correction_size(path: Path, env_id: str, seeds: list[int]) -> dict:
    """The mean absolute correction of the mount's motion (actions 0-2) by residual model ``path``
    over every step of the episodes ``seeds`` at which it is asked (on the observation its config
    names; a gated model only once its gate is open): as a share of the correction range, and in
    mm/s, None if it was never asked; {} for a model that is not a residual one."""
    spec = resolve_policy(str(path))
    env = gym.make(env_id, **spec.env_kwargs)
    try:
        agent = build_policy(spec, env)
        if not isinstance(agent, ResidualAgent):
            return {}
        seen = []
        predict = agent.model.predict

        def recording(obs, deterministic=True):
            residual, state = predict(obs, deterministic=deterministic)
            seen.append(np.abs(np.asarray(residual, dtype=float)[:RESIDUAL_DIMS]))
            return residual, state

        agent.model.predict = recording
        for s in seeds:
            run_episode(env, agent, s)
        share = float(np.mean(seen)) if seen else None
        speed = env.unwrapped.mount_spec.search_speed
        return {"policy": path.stem, "steps": len(seen), "mean_abs_correction": share,
                "mean_abs_correction_mm_s": None if share is None else share * agent.scale * speed * 1000.0,
                "scale": agent.scale}
    finally:
        env.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="berry_env/PickDense-v0")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=BENCH_SEED)
    parser.add_argument("--sigma", type=float, default=DEFAULT_SIGMA)
    parser.add_argument("--noise-seeds", type=int, default=3)
    parser.add_argument("--measure-episodes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    parser.add_argument("--base", default="controller", choices=sorted(BASE_POLICIES))
    parser.add_argument("--scale", type=float, default=RESIDUAL_SCALE)
    parser.add_argument("--measure", nargs="*", default=None,
                        help="residual model zips whose corrections to measure (default: the repository's on --base)")
    args = parser.parse_args(argv)
    if not (np.isfinite(args.sigma) and args.sigma > 0):
        raise SystemExit(f"--sigma must be a finite number > 0, got {args.sigma}")
    if not (np.isfinite(args.scale) and args.scale > 0):
        raise SystemExit(f"--scale must be a finite number > 0, got {args.scale}")
    seeds = list(range(args.seed, args.seed + args.episodes))
    plain_name, short_name = BASE_NAMES[args.base]
    runs = [(plain_name, None, 0), ("through the residual path, no correction", 0.0, 0)]
    runs += [(f"with noise, sigma {args.sigma:g}, noise seed {k}", args.sigma, k) for k in range(1, args.noise_seeds + 1)]
    t0 = time.time()
    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with ctx.Pool(args.workers) as pool:
        records = pool.map(_run, [(args.env, seeds, sigma, k, args.base, args.scale) for _, sigma, k in runs])
    plain = records[0]
    rows = []
    print(f"`python benchmarks/outcome_noise.py --env {args.env} --episodes {args.episodes} --seed {args.seed} "
          f"--sigma {args.sigma:g} --noise-seeds {args.noise_seeds} --base {args.base} --scale {args.scale:g}`: "
          f"{time.time() - t0:.0f} s\n")
    print(f"| run | damage-free | vs {short_name}, paired | episodes that differ at all |")
    print("|---|---:|---:|---:|")
    for (name, sigma, k), recs in zip(runs, records):
        picks = sum(r["damage_free_success"] for r in recs)
        c = paired_comparison(recs, plain)
        differ = sum(1 for a, b in zip(recs, plain) if a != b)
        rows.append({"run": name, "sigma": sigma, "noise_seed": k, "damage_free": picks, "episodes": len(recs),
                     "vs_base": c, "episodes_differing": differ})
        vs = "-" if sigma is None else format_paired(c)
        print(f"| {name} | {picks}/{len(recs)} = {picks / len(recs):.1%} | {vs} | {differ} |")
    if args.measure is None:  # the repository's residual policies on this base
        from cpu_variants import policy_zips

        configs = {p: model_config(str(p)) for p in policy_zips()}
        measured = [p for p, c in configs.items() if c.get("residual", False)
                    and c.get("residual_base", "controller") == args.base]
    else:
        measured = [Path(p) for p in args.measure]
    measure_seeds = seeds[:args.measure_episodes]
    sizes = [s for s in (correction_size(p, args.env, measure_seeds) for p in measured) if s]
    print(f"\nThe residual policies' corrections over episodes {measure_seeds[0]}..{measure_seeds[-1]}:\n")
    print("| policy | steps | mean absolute correction (share of its range) | in mm/s |")
    print("|---|---:|---:|---:|")
    for s in sizes:
        if s["mean_abs_correction"] is None:
            print(f"| {s['policy']} | 0 | - | - |")
        else:
            print(f"| {s['policy']} | {s['steps']} | {s['mean_abs_correction']:.3f} | "
                  f"{s['mean_abs_correction_mm_s']:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "corrections": sizes}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
