"""Soak: many resets and steps of one berry_env env in one process, watching its RSS.

    python benchmarks/soak.py [--env berry_env/PickDense-v0] [--resets 10000] [--steps 100000]
                              [--warmup-resets 500] [--sample-every 1000] [--json out.json]

One env, one process.  Actions are uniformly random from a seeded generator, the cut
command (``action[4]``) forced off (-1) except on a random ``--cut-prob`` (1 %) of the
steps, where it is on (+1) and the step runs the whole cut sequence and ends the
episode.  The env is reset when an episode ends and on a fixed schedule (reset due
whenever fewer than ``step * resets / steps`` resets have been made: every 10 steps for
the defaults), so one run reaches both totals; resets left over at the end (more
resets than steps asked for) are made back to back.  The run's first reset is counted.

RSS (resident set size, from ``psutil``) is sampled every ``--sample-every`` steps, at
the end of the warm-up (the first ``--warmup-resets`` resets) and at the end.  Growth is
measured from the end of the warm-up: the warm-up is where the one-off allocations
happen (module imports' lazy caches, pybullet's body pool and shape caches reaching the
largest scene drawn, malloc arenas reaching their working size).  The run PASSES when

* the peak RSS after the warm-up is at most ``RSS_GROWTH_BOUND_MB`` above the RSS at
  the end of the warm-up, and
* the steady growth, the least-squares slope of RSS against resets over the second
  half of the samples after the warm-up, is at most ``RSS_RATE_BOUND_MB_PER_1000``.

Exit code 1 on FAIL.  ``rss_growth`` and ``run_soak`` are the functions
``tests/test_soak.py`` runs with smaller totals.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time

import gymnasium as gym
import numpy as np
import psutil
import pybullet

import berry_env  # noqa: F401  (registers the berry_env ids)

RSS_GROWTH_BOUND_MB = 20.0
"""[MB] the most the RSS may rise after the warm-up over a whole soak (10,000 resets and
100,000 steps).  What a lab can run for days with: a 16 GB machine training 8 envs has
about 1 GB of headroom per env, and days of training are about a million resets per env,
so a steady leak must stay under 1 kB per reset (``RSS_RATE_BOUND_MB_PER_1000``, 10 MB
over the 9,500 resets after the warm-up), and the rest, 10 MB, is the allowance for
one-off growth that stops: pybullet keeps internal caches (collision shapes, the
bodies of the pooled world growing to the largest scene drawn so far, its contact and
constraint buffers growing to the most contacts seen), and glibc's malloc keeps freed
memory in its arenas rather than returning it, so the RSS creeps up by a few MB in the
first thousands of resets and then stays flat."""

RSS_RATE_BOUND_MB_PER_1000 = 1.0
"""[MB per 1000 resets] the most steady growth (1 kB a reset; see ``RSS_GROWTH_BOUND_MB``)."""

CUT_INDEX = 4


def rss_mb() -> float:
    """[MB] this process's resident set size now."""
    return psutil.Process().memory_info().rss / 1e6


def rss_growth(samples: list[dict], baseline_resets: int) -> dict:
    """Growth of the RSS ``samples`` (dicts with ``resets`` and ``rss_mb``) after the first one at or
    past ``baseline_resets`` resets: ``baseline_mb``, ``final_mb``, ``peak_growth_mb`` (peak after the
    baseline minus the baseline), ``final_growth_mb``, ``per_1000_resets_mb`` (final growth per 1000
    resets after the baseline) and ``steady_mb_per_1000`` (least-squares slope of RSS against resets
    over the second half of the samples after the baseline, NaN with fewer than 3 there)."""
    after = [s for s in samples if s["resets"] >= baseline_resets]
    if not after:
        raise ValueError(f"no RSS sample at or past {baseline_resets} resets")
    base, last = after[0], after[-1]
    peak = max(s["rss_mb"] for s in after)
    n_after = last["resets"] - base["resets"]
    tail = after[len(after) // 2:]
    if len(tail) >= 3 and tail[-1]["resets"] > tail[0]["resets"]:
        x = np.array([s["resets"] for s in tail], dtype=float)
        y = np.array([s["rss_mb"] for s in tail], dtype=float)
        steady = float(np.polyfit(x, y, 1)[0] * 1000.0)
    else:
        steady = float("nan")
    return {
        "baseline_resets": base["resets"], "baseline_steps": base["steps"], "baseline_mb": base["rss_mb"],
        "final_mb": last["rss_mb"], "peak_growth_mb": peak - base["rss_mb"],
        "final_growth_mb": last["rss_mb"] - base["rss_mb"],
        "per_1000_resets_mb": (last["rss_mb"] - base["rss_mb"]) / n_after * 1000.0 if n_after else float("nan"),
        "steady_mb_per_1000": steady, "resets_after_baseline": n_after,
    }


def _bodies(env) -> int | None:
    try:
        return int(env.unwrapped.world.client.getNumBodies())
    except (AttributeError, TypeError, ValueError, pybullet.error):  # not a berry_env env, or a closed client
        return None


def run_soak(env_id: str = "berry_env/PickDense-v0", resets: int = 10_000, steps: int = 100_000,
             warmup_resets: int = 500, sample_every: int = 1000, cut_prob: float = 0.01, seed: int = 0,
             progress=None, env_kwargs: dict | None = None) -> dict:
    """``resets`` resets and ``steps`` steps of ``gym.make(env_id)`` in this process (see the module
    docstring); returns the RSS ``samples``, the counts and times, and ``rss_growth`` of the samples
    from the end of the warm-up.  ``progress(sample)`` is called with each sample; ``env_kwargs``
    go to ``gym.make``."""
    if warmup_resets >= resets:
        raise ValueError(f"warmup_resets ({warmup_resets}) must be fewer than resets ({resets})")
    t_start = time.perf_counter()
    env = gym.make(env_id, **(env_kwargs or {}))
    space = env.action_space
    berry = env_id.split(":")[-1].startswith("berry_env/")
    rng = np.random.default_rng(seed)
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    samples: list[dict] = []
    counts = {"steps": 0, "resets": 0, "cuts": 0, "episode_ends": 0}
    step_s = reset_s = 0.0
    extra: dict = {}
    stepping_done = False

    def sample(tag: str = "") -> None:
        s = {"steps": counts["steps"], "resets": counts["resets"], "rss_mb": rss_mb(),
             "elapsed_s": time.perf_counter() - t_start, "tag": tag}
        if samples and (samples[-1]["steps"], samples[-1]["resets"]) == (s["steps"], s["resets"]):
            s["tag"] = ", ".join(t for t in (samples[-1]["tag"], tag) if t)  # the same point: one sample
            samples[-1] = s
            return
        samples.append(s)
        if progress is not None:
            progress(s)

    def reset(seed_=None) -> None:
        nonlocal reset_s
        t = time.perf_counter()
        env.reset(seed=seed_)
        reset_s += time.perf_counter() - t
        counts["resets"] += 1
        if counts["resets"] == warmup_resets:
            sample("warm-up end")
            extra["bodies_at_warmup"] = _bodies(env)
            extra["gc_objects_at_warmup"] = len(gc.get_objects())
        elif stepping_done and counts["resets"] % sample_every == 0:
            sample()  # the back-to-back resets after the steps

    try:
        sample("start")
        reset(seed)
        for k in range(1, steps + 1):
            action = rng.uniform(low, high).astype(space.dtype)
            if berry:
                cut = rng.random() < cut_prob
                action[CUT_INDEX] = 1.0 if cut else -1.0
                counts["cuts"] += int(cut)
            t = time.perf_counter()
            _, _, term, trunc, _ = env.step(action)
            step_s += time.perf_counter() - t
            counts["steps"] = k
            due = k * resets // steps
            if term or trunc:
                counts["episode_ends"] += 1
                reset()
            while counts["resets"] < due:
                reset()
            if k % sample_every == 0:
                sample()
        stepping_done = True
        while counts["resets"] < resets:
            reset()
        sample("end")
        extra["bodies_at_end"] = _bodies(env)
        extra["gc_objects_at_end"] = len(gc.get_objects())
    finally:
        env.close()
    wall = time.perf_counter() - t_start
    return {
        "env_id": env_id, "resets": counts["resets"], "steps": counts["steps"], "cuts": counts["cuts"],
        "episode_ends": counts["episode_ends"], "warmup_resets": warmup_resets, "wall_s": wall,
        "step_s": step_s, "reset_s": reset_s, "steps_per_s": counts["steps"] / step_s if step_s else float("nan"),
        "reset_ms": reset_s / counts["resets"] * 1e3, "samples": samples,
        "growth": rss_growth(samples, warmup_resets), **extra,
    }


def verdict(growth: dict, bound_mb: float = RSS_GROWTH_BOUND_MB,
            rate_bound: float = RSS_RATE_BOUND_MB_PER_1000) -> tuple[bool, list[str]]:
    """(passed, reasons for a FAIL) of ``rss_growth``'s result against the bounds."""
    reasons = []
    if growth["peak_growth_mb"] > bound_mb:
        reasons.append(f"peak growth {growth['peak_growth_mb']:.1f} MB > {bound_mb} MB")
    if growth["steady_mb_per_1000"] > rate_bound:  # NaN (too few samples) compares False
        reasons.append(f"steady growth {growth['steady_mb_per_1000']:.2f} MB/1000 resets > {rate_bound}")
    return not reasons, reasons


def close_cycle(env_id: str = "berry_env/PickDense-v0", envs: int = 30, warmup: int = 5,
                steps: int = 5, seed: int = 0) -> dict:
    """Make, reset, step ``steps`` times and close ``warmup`` + ``envs`` envs one after the other; the
    RSS after each close (``rss_mb``, after the warm-up ones), its growth over the ``envs`` measured
    ones (``growth_mb``: last minus the RSS after the warm-up), and whether every closed berry_env
    env's pybullet client is disconnected (``all_disconnected``)."""
    berry = env_id.split(":")[-1].startswith("berry_env/")
    rss, disconnected = [], []
    base = None
    for i in range(warmup + envs):
        env = gym.make(env_id)
        env.reset(seed=seed + i)
        env.action_space.seed(seed + i)
        for _ in range(steps):
            action = env.action_space.sample()
            if berry:
                action[CUT_INDEX] = -1.0
            env.step(action)
        world = getattr(env.unwrapped, "world", None)
        cid = getattr(getattr(world, "client", None), "_client", None)
        env.close()
        if cid is not None:
            disconnected.append(not pybullet.getConnectionInfo(physicsClientId=cid)["isConnected"])
        del env, world
        if i == warmup - 1:
            base = rss_mb()
        elif i >= warmup:
            rss.append(rss_mb())
    if base is None:
        base = rss[0]
    return {"env_id": env_id, "envs": envs, "warmup": warmup, "baseline_mb": base, "rss_mb": rss,
            "growth_mb": rss[-1] - base, "peak_growth_mb": max(rss) - base,
            "all_disconnected": all(disconnected) if disconnected else None, "checked": len(disconnected)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="berry_env/PickDense-v0")
    parser.add_argument("--resets", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--warmup-resets", type=int, default=500)
    parser.add_argument("--sample-every", type=int, default=1000, help="steps between RSS samples")
    parser.add_argument("--cut-prob", type=float, default=0.01, help="fraction of steps with the cut command on")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--obs-mode", default=None, help="a berry_env obs_mode (default: the env's), e.g. depth")
    parser.add_argument("--bound-mb", type=float, default=RSS_GROWTH_BOUND_MB)
    parser.add_argument("--table-rows", type=int, default=12, help="RSS samples shown in the table")
    parser.add_argument("--json", default=None, help="also write the result (every sample) to this JSON file")
    args = parser.parse_args()

    def progress(s):
        if s["tag"] or s["steps"] % (args.sample_every * 10) == 0:
            print(f"  {s['steps']:>7} steps {s['resets']:>6} resets {s['rss_mb']:8.1f} MB "
                  f"{s['elapsed_s']:7.1f} s {s['tag']}", file=sys.stderr, flush=True)

    kwargs = {} if args.obs_mode is None else {"obs_mode": args.obs_mode}
    r = run_soak(args.env, args.resets, args.steps, args.warmup_resets, args.sample_every, args.cut_prob,
                 args.seed, progress, kwargs)
    r["env_kwargs"] = kwargs
    g = r["growth"]
    # the bound is the whole soak's, not scaled down for a shorter run
    passed, reasons = verdict(g, args.bound_mb)
    r.update(passed=passed, reasons=reasons, bound_mb=args.bound_mb, rate_bound=RSS_RATE_BOUND_MB_PER_1000,
             machine={"cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
                      "python": platform.python_version(), "platform": platform.platform()})

    print(f"\n{r['env_id']}{' ' + str(kwargs) if kwargs else ''}: {r['resets']} resets, {r['steps']} steps ({r['cuts']} with the cut command on, "
          f"{r['episode_ends']} episode ends), one process; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, Python {platform.python_version()}\n")
    s = r["samples"]
    pick = sorted({0, len(s) - 1, *np.linspace(0, len(s) - 1, max(2, args.table_rows)).round().astype(int).tolist(),
                   *[i for i, x in enumerate(s) if x["tag"] == "warm-up end"]})
    print("| steps | resets | RSS [MB] | vs warm-up end [MB] | elapsed [s] | |")
    print("|---:|---:|---:|---:|---:|---|")
    for i in pick:
        x = s[i]
        d = f"{x['rss_mb'] - g['baseline_mb']:+.1f}" if x["resets"] >= g["baseline_resets"] else "-"
        print(f"| {x['steps']} | {x['resets']} | {x['rss_mb']:.1f} | {d} | {x['elapsed_s']:.1f} | {x['tag']} |")
    print(f"\ngrowth after the warm-up ({g['baseline_resets']} resets, {g['baseline_mb']:.1f} MB): "
          f"final {g['final_growth_mb']:+.2f} MB, peak {g['peak_growth_mb']:+.2f} MB over "
          f"{g['resets_after_baseline']} resets = {g['per_1000_resets_mb']:+.3f} MB per 1000 resets; "
          "steady (slope, second half) " + (f"{g['steady_mb_per_1000']:+.3f} MB per 1000 resets"
          if np.isfinite(g["steady_mb_per_1000"]) else "n/a (fewer than 3 samples there)"))
    if r.get("bodies_at_warmup") is not None:
        print(f"pybullet bodies: {r['bodies_at_warmup']} at the warm-up end, {r['bodies_at_end']} at the end; "
              f"Python objects (gc): {r['gc_objects_at_warmup']} -> {r['gc_objects_at_end']}")
    print(f"wall time {r['wall_s']:.1f} s; {r['steps_per_s']:.0f} steps/s (step time only), "
          f"{r['reset_ms']:.2f} ms per reset, {r['steps'] / r['wall_s']:.0f} steps/s overall")
    print(f"bound: peak growth <= {args.bound_mb} MB and steady growth <= {RSS_RATE_BOUND_MB_PER_1000} MB per "
          f"1000 resets: {'PASS' if passed else 'FAIL (' + '; '.join(reasons) + ')'}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(r, fh, indent=2)
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
