"""Total env steps per second of vectorised berry_env envs on 1 and 2 workers, with
panda-gym's PandaPickAndPlace-v3 measured in the same run as the reference.

    python benchmarks/vec_scaling.py [--env ID ...] [--steps 2000] [--warmup 100]
                                     [--repeats 3] [--json out.json]

Vector envs measured, for each env id:

* Gymnasium ``SyncVectorEnv`` with 1 and 2 envs (one process: no parallelism, the
  2-env row shows only the batching overhead);
* Gymnasium ``AsyncVectorEnv`` with 1 and 2 worker processes (``context="forkserver"``);
* Stable-Baselines3 ``SubprocVecEnv`` with 1 and 2 worker processes
  (``start_method="forkserver"``);
* Stable-Baselines3 ``DummyVecEnv`` with 1 env, the single-process reference;
* the same two kinds with workers that poll their pipe for up to 2 ms before they
  sleep on it (``AsyncVectorEnv, polling``: ``worker=berry_env.vector.polling_worker``;
  ``SubprocVecEnv, polling``: ``agents.training.vec_env.PollingSubprocVecEnv``), which spares a
  worker the slow first step after a sleep (below).

Load: uniformly random actions from a seeded generator (the same sequence for every
vector env), with a berry_env action's cut command (``action[4]``) forced to -1, so
every step is a motion step (the steps a training loop spends searching and
aligning, almost all of its steps; a cut step runs a 1 s sequence and ends the
episode).  Episodes end at the time limit and the vector env resets them itself
(Gymnasium's default next-step autoreset, SB3's same-step autoreset); those resets are
in the time.  Every vector env is reset with a fixed seed, stepped ``--warmup`` times
untimed, then ``--steps`` env steps in total (``--steps / workers`` vector steps) are
timed ``--repeats`` times; the table gives the best repeat (the least disturbed by
whatever else runs on the machine).  Env ids without a ``module:`` prefix are made as
``berry_env:ID`` or ``panda_gym:ID`` (as ``functools.partial(gym.make, ...)``), so a
forkserver worker imports the package that registers the id.

Target: 2 workers at least ``TARGET_SPEEDUP`` (1.8) times 1 worker of the
same kind, for the kinds with worker processes (AsyncVectorEnv, SubprocVecEnv).  The
main process needs CPU too: it draws the actions, pickles them to the workers and
unpickles and batches the observations, and it waits on pipes.  On a 2-core machine
2 workers and the main process compete for the 2 cores.  A ratio above 2x is possible
all the same: the 1-worker row pays for every sleep of the main process and its worker
on their pipes (see "a step after idling" below), and with 2 polling workers both
cores stay busy.  CPU columns, over the best repeat's wall time (100% = one core busy): ``main
CPU`` this process, ``workers CPU`` its worker processes together, ``others CPU`` every
other process on the machine (from its CPU times): a speed-up missed while others use a
core says the machine was shared, not that the vector env does not scale.

Two measurements of the machine itself follow the table, for each env id:

* **independent processes**: 1 and 2 processes, each stepping its own env in a plain
  loop (no vector env, no pipes), started together; their steps/s added up.  This is
  the most 2 workers can give on this machine (its cores, caches and memory), with
  nothing spent on passing actions and observations;
* **a step after idling**: the mean time of one env step in this process, stepped
  back to back and with the process asleep for ``IDLE_S`` (0.4 ms, about what a
  vector-env worker waits for its next action) before each step.  A worker waiting on
  its pipe sleeps like that between its steps.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time

import gymnasium as gym
import numpy as np
import psutil

import berry_env  # noqa: F401  (registers the berry_env ids)

TARGET_SPEEDUP = 1.8
"""2 workers vs 1 worker of the same kind: the speed-up the vector envs are expected to reach."""

DEFAULT_ENVS = ("berry_env/PickDense-v0", "PandaPickAndPlace-v3")
CUT_INDEX = 4
"""berry_env's cut command (action[4]), forced to -1 here."""

CONFIGS = (
    ("SyncVectorEnv", 1), ("SyncVectorEnv", 2),
    ("AsyncVectorEnv", 1), ("AsyncVectorEnv", 2),
    ("SubprocVecEnv", 1), ("SubprocVecEnv", 2),
    ("DummyVecEnv", 1),
    ("AsyncVectorEnv, polling", 1), ("AsyncVectorEnv, polling", 2),
    ("SubprocVecEnv, polling", 1), ("SubprocVecEnv, polling", 2),
)
PARALLEL_KINDS = ("AsyncVectorEnv", "SubprocVecEnv", "AsyncVectorEnv, polling", "SubprocVecEnv, polling")
IDLE_S = 0.0004
"""[s] the sleep before each step in the step-after-idling measurement."""


def qualified_id(env_id: str) -> str:
    """``module:id`` so that ``gym.make`` in a fresh (forkserver) worker imports the registering package."""
    if ":" in env_id:
        return env_id
    if env_id.startswith("berry_env/"):
        return f"berry_env:{env_id}"
    if env_id.startswith("Panda"):
        return f"panda_gym:{env_id}"
    return env_id


def is_berry(env_id: str) -> bool:
    return env_id.split(":")[-1].startswith("berry_env/")


def machine() -> dict:
    cpu = platform.processor() or ""
    if not cpu or cpu == platform.machine():
        try:
            with open("/proc/cpuinfo", encoding="utf-8") as fh:
                cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
        except OSError:
            pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    return {
        "cpu": cpu or platform.machine(), "cpu_count": os.cpu_count(), "usable_cpus": usable,
        "python": platform.python_version(), "platform": platform.platform(),
        "load_avg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "gymnasium": gym.__version__,
    }


_NOT_BUSY = ("idle", "iowait", "guest", "guest_nice")
"""Fields of ``psutil.cpu_times`` that are not time a core was busy (guest and guest_nice time are
already counted in user and nice)."""


def cpu_snapshot(pids: list[int]) -> tuple[float, float, float]:
    """(CPU seconds of the whole machine busy, of this process, of the processes ``pids``), from
    ``psutil``; the processes' figure is NaN if one of them cannot be read (ended, not permitted)."""
    times = psutil.cpu_times()
    busy = sum(getattr(times, f) for f in times._fields if f not in _NOT_BUSY)  # all but idle and iowait
    workers = 0.0
    for pid in pids:
        try:
            t = psutil.Process(pid).cpu_times()
            workers += t.user + t.system
        except psutil.Error:
            workers = float("nan")
    return busy, time.process_time(), workers


def make_vec(kind: str, env_id: str, workers: int):
    fns = [functools.partial(gym.make, qualified_id(env_id)) for _ in range(workers)]
    if kind == "SyncVectorEnv":
        return gym.vector.SyncVectorEnv(fns)
    if kind == "AsyncVectorEnv":
        return gym.vector.AsyncVectorEnv(fns, context="forkserver")
    if kind == "AsyncVectorEnv, polling":
        from berry_env.vector import polling_worker

        return gym.vector.AsyncVectorEnv(fns, context="forkserver", worker=polling_worker)
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if kind == "SubprocVecEnv":
        return SubprocVecEnv(fns, start_method="forkserver")
    if kind == "SubprocVecEnv, polling":
        from agents.training.vec_env import PollingSubprocVecEnv

        return PollingSubprocVecEnv(fns, start_method="forkserver")
    if kind == "DummyVecEnv":
        return DummyVecEnv(fns)
    raise ValueError(f"unknown vector env kind {kind!r}")


def action_batches(space: gym.spaces.Box, count: int, workers: int, berry: bool, seed: int) -> np.ndarray:
    """``count`` batches of ``workers`` uniform random actions, cut command forced to -1 for berry_env."""
    rng = np.random.default_rng(seed)
    low, high = np.broadcast_to(space.low, space.shape), np.broadcast_to(space.high, space.shape)
    actions = rng.uniform(low, high, size=(count, workers, *space.shape)).astype(space.dtype)
    if berry:
        actions[..., CUT_INDEX] = -1.0
    return actions


def measure(kind: str, env_id: str, workers: int, steps: int, warmup: int, repeats: int, seed: int = 0) -> dict:
    """Best-of-``repeats`` total env steps/s of ``steps`` env steps on ``workers`` envs."""
    t_make = time.perf_counter()
    vec = make_vec(kind, env_id, workers)
    sb3 = kind.startswith(("SubprocVecEnv", "DummyVecEnv"))
    try:
        if sb3:
            vec.seed(seed)
            vec.reset()
            space = vec.action_space
        else:
            vec.reset(seed=seed)
            space = vec.single_action_space
        make_s = time.perf_counter() - t_make
        vsteps = max(1, steps // workers)
        actions = action_batches(space, warmup + repeats * vsteps, workers, is_berry(env_id), seed)
        for a in actions[:warmup]:
            vec.step(a)
        pids = [p.pid for p in getattr(vec, "processes", [])]
        best, cpu, dones = 0.0, (0.0, 0.0, 0.0), 0
        for r in range(repeats):
            batch = actions[warmup + r * vsteps: warmup + (r + 1) * vsteps]
            s0, w0 = cpu_snapshot(pids), time.perf_counter()
            for a in batch:
                out = vec.step(a)
                dones += int(np.count_nonzero(out[2])) if sb3 else int(np.count_nonzero(out[2] | out[3]))
            wall = time.perf_counter() - w0
            s1 = cpu_snapshot(pids)
            rate = vsteps * workers / wall
            if rate > best:
                best, cpu = rate, tuple((b - a) / wall for a, b in zip(s0, s1))
    finally:
        vec.close()
    return {"env_id": env_id, "vector_env": kind, "workers": workers, "steps_per_s": best,
            "main_cpu": cpu[1], "workers_cpu": cpu[2] if pids else None,
            "other_cpu": cpu[0] - cpu[1] - (cpu[2] if pids else 0.0), "episodes_ended": dones, "timed_env_steps": vsteps * workers,
            "repeats": repeats, "make_s": make_s}


def _plain_loop(env_id: str, steps: int, warmup: int, seed: int, start, results) -> None:
    """One independent process: make the env, step it ``warmup`` times, wait for ``start``, then
    time ``steps`` steps (resetting ended episodes); put (steps/s, CPU s per step) in ``results``."""
    try:
        env = gym.make(qualified_id(env_id))
        env.reset(seed=seed)
        actions = action_batches(env.action_space, warmup + steps, 1, is_berry(env_id), seed)[:, 0]
        for i, a in enumerate(actions):
            if i == warmup:
                start.wait()
                t0, c0 = time.perf_counter(), time.process_time()
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        results.put((steps / (time.perf_counter() - t0), (time.process_time() - c0) / steps))
        env.close()
    except BaseException as exc:  # the parent must not wait forever for a result
        results.put(exc)
        raise


def independent_processes(env_id: str, processes: int, steps: int, warmup: int, repeats: int, seed: int = 0) -> dict:
    """Best-of-``repeats`` steps/s of ``processes`` separate processes stepping their own env at once, added up."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    best = 0.0
    for _ in range(repeats):
        start, results = ctx.Event(), ctx.Queue()
        procs = [ctx.Process(target=_plain_loop, args=(env_id, steps, warmup, seed + k, start, results))
                 for k in range(processes)]
        for p in procs:
            p.start()
        start.set()
        got = [results.get(timeout=600) for _ in procs]
        for p in procs:
            p.join()
        errors = [g for g in got if isinstance(g, BaseException)]
        if errors:
            raise RuntimeError(f"an independent process failed: {errors[0]!r}")
        best = max(best, sum(rate for rate, _ in got))
    return {"env_id": env_id, "processes": processes, "steps_per_s": best}


def step_after_idle(env_id: str, steps: int, seed: int = 0) -> dict:
    """Mean wall time [us] of one env step, stepped back to back and after ``IDLE_S`` of sleep each."""
    env = gym.make(qualified_id(env_id))
    actions = action_batches(env.action_space, steps, 1, is_berry(env_id), seed)[:, 0]
    out = {"env_id": env_id}
    for label, idle in (("back_to_back_us", 0.0), ("after_idle_us", IDLE_S), ("back_to_back_again_us", 0.0)):
        env.reset(seed=seed)
        spent = 0.0
        for a in actions:
            if idle:
                time.sleep(idle)
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(a)
            spent += time.perf_counter() - t0
            if term or trunc:
                env.reset()
        out[label] = spent / steps * 1e6
    env.close()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", nargs="+", default=list(DEFAULT_ENVS), help="env ids (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps per row and repeat (all workers)")
    parser.add_argument("--warmup", type=int, default=100, help="untimed vector steps before timing")
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats per row; the best is reported")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write machine and rows to this JSON file")
    args = parser.parse_args()

    env_ids = []
    for env_id in args.env:
        if env_id.split(":")[-1].startswith("Panda"):
            try:
                import panda_gym  # noqa: F401
            except ImportError:
                print(f"panda-gym not installed: skipping {env_id} (pip install panda-gym)")
                continue
        env_ids.append(env_id)

    info = machine()
    t_run = time.perf_counter()
    rows = []
    for env_id in env_ids:
        for kind, workers in CONFIGS:
            rows.append(measure(kind, env_id, workers, args.steps, args.warmup, args.repeats, args.seed))
            print(f"  {env_id} {kind} x{workers}: {rows[-1]['steps_per_s']:.0f} steps/s", file=sys.stderr, flush=True)
    machine_rows, idle_rows = [], []
    for env_id in env_ids:
        for n in (1, 2):
            machine_rows.append(independent_processes(env_id, n, args.steps, args.warmup, args.repeats, args.seed))
        idle_rows.append(step_after_idle(env_id, args.steps, args.seed))
        print(f"  {env_id}: machine measurements done", file=sys.stderr, flush=True)
    run_s = time.perf_counter() - t_run

    by_key = {(r["env_id"], r["vector_env"], r["workers"]): r for r in rows}
    for r in rows:
        one = by_key.get((r["env_id"], r["vector_env"], 1))
        ref = by_key.get((r["env_id"], "DummyVecEnv", 1))
        r["speedup_vs_1"] = r["steps_per_s"] / one["steps_per_s"] if one else None
        r["vs_dummy_1"] = r["steps_per_s"] / ref["steps_per_s"] if ref else None

    print(f"\n{info['cpu']}, {info['cpu_count']} CPUs ({info['usable_cpus']} usable), Python {info['python']}, "
          f"gymnasium {info['gymnasium']}, load average {info['load_avg_1min']:.2f} at start\n"
          f"{args.steps} timed env steps per row (all workers together), best of {args.repeats}, after "
          f"{args.warmup} vector steps of warm-up; random actions, berry_env's cut command forced to -1 "
          f"(motion steps only)\n")
    print("| env | vector env | workers | steps/s | speed-up vs 1 worker | vs DummyVecEnv 1 | main CPU | workers CPU | others CPU | episodes ended |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        sp = f"{r['speedup_vs_1']:.2f}x" if r["speedup_vs_1"] is not None else "-"
        vd = f"{r['vs_dummy_1']:.2f}x" if r["vs_dummy_1"] is not None else "-"
        wc = f"{r['workers_cpu'] * 100:.0f}%" if r["workers_cpu"] is not None else "-"
        print(f"| {r['env_id']} | {r['vector_env']} | {r['workers']} | {r['steps_per_s']:.0f} | {sp} | {vd} "
              f"| {r['main_cpu'] * 100:.0f}% | {wc} | {r['other_cpu'] * 100:.0f}% | {r['episodes_ended']} |")
    print(f"\ntarget: 2 workers >= {TARGET_SPEEDUP}x 1 worker of the same kind")
    targets = []
    for env_id in env_ids:
        for kind in PARALLEL_KINDS:
            two = by_key.get((env_id, kind, 2))
            if two is None:
                continue
            ok = two["speedup_vs_1"] >= TARGET_SPEEDUP
            targets.append({"env_id": env_id, "vector_env": kind, "speedup": two["speedup_vs_1"], "ok": ok})
            print(f"- {env_id} {kind}: {two['speedup_vs_1']:.2f}x {'ok' if ok else 'missed'}")
    if info["usable_cpus"] and info["usable_cpus"] <= 2:
        print(f"  ({info['usable_cpus']} usable CPUs: 2 workers and the main process share them)")
    others = [r["other_cpu"] for r in rows if np.isfinite(r["other_cpu"])]
    if others and float(np.mean(others)) > 0.25:
        print(f"  warning: other processes used {np.mean(others):.2f} cores on average while the rows were timed; "
              "the speed-ups measure the shared machine, not the vector envs")
    print("\nThe machine: 1 and 2 independent processes, each stepping its own env in a plain loop "
          "(no vector env), their steps/s added up\n")
    print("| env | processes | steps/s | speed-up vs 1 process |")
    print("|---|---:|---:|---:|")
    for r in machine_rows:
        one = next(m for m in machine_rows if m["env_id"] == r["env_id"] and m["processes"] == 1)
        r["speedup_vs_1"] = r["steps_per_s"] / one["steps_per_s"]
        print(f"| {r['env_id']} | {r['processes']} | {r['steps_per_s']:.0f} | {r['speedup_vs_1']:.2f}x |")
    print(f"\nOne env step in one process, back to back and after {IDLE_S * 1e3:.1f} ms asleep before each "
          f"({args.steps} steps each)\n")
    print("| env | back to back [us] | after sleeping [us] | back to back again [us] | after sleeping vs back to back |")
    print("|---|---:|---:|---:|---:|")
    for r in idle_rows:
        base = (r["back_to_back_us"] + r["back_to_back_again_us"]) / 2.0
        r["slowdown"] = r["after_idle_us"] / base
        print(f"| {r['env_id']} | {r['back_to_back_us']:.0f} | {r['after_idle_us']:.0f} | "
              f"{r['back_to_back_again_us']:.0f} | {r['slowdown']:.2f}x |")
    print(f"\nwall time {run_s:.1f} s")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"machine": info, "args": vars(args), "rows": rows, "targets": targets,
                       "independent_processes": machine_rows, "step_after_idle": idle_rows, "wall_s": run_s},
                      fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
