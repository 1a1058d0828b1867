"""Whether the residual SB3 policies' deterministic actions (the residual test policies in
``tests/data/policies/``, PPO and TQC) depend on the CPU, with torch's ``predict``
and with the portable path (``agents.inference.portable``).

    python benchmarks/policy_portability.py actions  [--n-obs 3000] [--json out.json]
    python benchmarks/policy_portability.py episodes [--episodes 20] [--seed 3000000] [--json out.json]
    python benchmarks/policy_portability.py bench    [--episodes 50] [--seed 0] [--json out.json]
    python benchmarks/policy_portability.py speed    [--calls 2000]

``actions``: observations from the paper controller's PickDense-v0 episodes (the residual policies'
augmented observation: env observation, phase one-hot, the controller's action) are fed one at a time
to each policy in separate processes, one per variant of the settings that choose torch's,
MKL's, OpenBLAS's, numpy's and glibc's kernels (``TORCH_VARIANTS``, ``PORTABLE_VARIANTS``); each
variant's actions are compared bit for bit with the first one's, and torch's with the portable
path's.  ``episodes``: ``agents.evaluation.evaluate`` records of each policy under the torch variants
compared with the first.  ``bench``: ``evaluate`` with each backend on the same seeds, compared record
by record.  ``speed``: the time of one ``predict`` call (batch 1) with each backend.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
POLICIES = {name: ROOT / "tests" / "data" / "policies" / f"{name}.zip" for name in ("ppo_dense_residual", "tqc_dense_residual")}
ENV_ID = "berry_env/PickDense-v0"

# (label, environment variables, torch threads); the first is the reference each is compared with.
# This machine's CPU has AVX2 and FMA but no AVX-512: torch accepts ATEN_CPU_CAPABILITY=avx512 without
# a machine that has it, so that row does not stand for an AVX-512 CPU.
TORCH_VARIANTS = [
    ("native (avx2), 2 threads", {}, 2),
    ("ATEN_CPU_CAPABILITY=default", {"ATEN_CPU_CAPABILITY": "default"}, 2),
    ("ATEN_CPU_CAPABILITY=avx2", {"ATEN_CPU_CAPABILITY": "avx2"}, 2),
    ("ATEN_CPU_CAPABILITY=avx512 (no AVX-512 here)", {"ATEN_CPU_CAPABILITY": "avx512"}, 2),
    ("MKL_CBWR=COMPATIBLE", {"MKL_CBWR": "COMPATIBLE"}, 2),
    ("1 thread", {}, 1),
    ("default + MKL_CBWR=COMPATIBLE + 1 thread", {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"}, 1),
]
PORTABLE_VARIANTS = TORCH_VARIANTS + [
    ("OPENBLAS_CORETYPE=Prescott", {"OPENBLAS_CORETYPE": "Prescott"}, 2),
    ("OPENBLAS_CORETYPE=Haswell", {"OPENBLAS_CORETYPE": "Haswell"}, 2),
    ("NPY_DISABLE_CPU_FEATURES=X86_V3", {"NPY_DISABLE_CPU_FEATURES": "X86_V3"}, 2),
    ("GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA", {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA"}, 2),
]
_VARIANT_KEYS = ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "GLIBC_TUNABLES",
                 "BERRY_POLICY_BACKEND", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def collect_observations(n_obs: int, seed: int = 3_000_000) -> np.ndarray:
    """At least ``n_obs`` augmented observations (``agents.inference.residual.augment``: what a residual policy
    sees) from the paper controller's PickDense-v0 episodes, seeds ``seed``, ``seed + 1``, ...; float32,
    shape (n, 23), cut to ``n_obs``."""
    import gymnasium as gym

    import berry_env  # noqa: F401
    from agents.evaluation import run_episode
    from agents.inference.residual import RESIDUAL_DIMS, ResidualAgent

    seen: list[np.ndarray] = []

    class Recorder:  # a zero correction: the controller's own episode
        def predict(self, obs, deterministic=True):
            seen.append(np.array(obs, dtype=np.float32))
            return np.zeros(RESIDUAL_DIMS, dtype=np.float32), None

    env = gym.make(ENV_ID)
    try:
        agent = ResidualAgent(Recorder(), env, 0.3)
        s = seed
        while len(seen) < n_obs:
            run_episode(env, agent, s)
            s += 1
    finally:
        env.close()
    return np.stack(seen[:n_obs])


def child_env(extra: dict) -> dict:
    """This process's environment without the variant settings, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in _VARIANT_KEYS}
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.update(extra)
    return env


def _child_actions(args) -> int:
    """Child process: the deterministic actions (one ``predict`` per observation) of ``--policy`` with
    ``--backend`` for the observations in ``--obs``, saved to ``--out``."""
    import torch

    torch.set_num_threads(args.threads)
    from agents.inference.algorithms import load_sb3_model
    from agents.inference.portable import inference_policy

    policy = inference_policy(load_sb3_model(args.policy), args.backend)
    obs = np.load(args.obs)
    actions = np.stack([policy.predict(o, deterministic=True)[0] for o in obs]).astype(np.float32)
    np.save(args.out, actions)
    print(json.dumps({"capability": torch.backends.cpu.get_cpu_capability(), "threads": torch.get_num_threads()}))
    return 0


def _child_episodes(args) -> int:
    """Child process: ``evaluate`` records of ``--policy`` (backend from ``$BERRY_POLICY_BACKEND``) as JSON."""
    import torch

    torch.set_num_threads(args.threads)
    from agents.evaluation import evaluate

    result = evaluate(args.policy, ENV_ID, args.episodes, seed=args.seed, workers=1)
    Path(args.out).write_text(json.dumps(result["episodes_detail"]))
    return 0


def _run_child(argv: list[str], extra_env: dict) -> str | None:
    """Run this script's child mode ``argv`` with ``extra_env``; its last line of output, or None if the
    CPU could not run it (SIGILL: an instruction set the CPU lacks)."""
    out = subprocess.run([sys.executable, __file__, *argv], env=child_env(extra_env), cwd=ROOT,
                         capture_output=True, text=True, check=False)
    if out.returncode == -4:
        return None
    if out.returncode:
        raise RuntimeError(f"{argv[0]} {extra_env} failed ({out.returncode}): {out.stderr[-2000:]}")
    return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""


def _ulps(a: np.ndarray, b: np.ndarray) -> int:
    """The largest distance in float32 ulps between two float32 arrays of one sign pattern."""
    ia, ib = a.astype(np.float32).view(np.int32).astype(np.int64), b.astype(np.float32).view(np.int32).astype(np.int64)
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    return int(np.abs(ia - ib).max()) if a.size else 0


def compare_actions(a: np.ndarray, ref: np.ndarray) -> dict:
    """How ``a`` differs from ``ref`` (both (n, dims)): observations with any differing component,
    components differing, the largest absolute difference and distance in float32 ulps."""
    diff = a != ref
    return {"obs_differ": int(diff.any(axis=1).sum()), "components_differ": int(diff.sum()), "n_obs": len(a),
            "max_abs": float(np.abs(a.astype(np.float64) - ref).max()), "max_ulps": _ulps(a, ref)}


def actions_hash(actions: np.ndarray) -> str:
    """SHA-256 of the float32 actions' bytes (C order)."""
    return hashlib.sha256(np.ascontiguousarray(actions, dtype=np.float32).tobytes()).hexdigest()


def measure_actions(n_obs: int) -> dict:
    """The ``actions`` report (see the module docstring)."""
    report: dict = {"n_obs": n_obs, "policies": {}}
    with tempfile.TemporaryDirectory() as tmp:
        obs_path = Path(tmp) / "obs.npy"
        np.save(obs_path, collect_observations(n_obs))
        for name, path in POLICIES.items():
            rows = {}
            for backend, variants in (("torch", TORCH_VARIANTS), ("portable", PORTABLE_VARIANTS)):
                ref = None
                for i, (label, extra, threads) in enumerate(variants):
                    out = Path(tmp) / f"{name}_{backend}_{i}.npy"
                    info = _run_child(["_actions", "--policy", str(path), "--backend", backend, "--obs", str(obs_path),
                                       "--out", str(out), "--threads", str(threads)], extra)
                    if info is None:
                        rows[(backend, label)] = {"status": "SIGILL: the CPU cannot run it"}
                        continue
                    a = np.load(out)
                    if ref is None:
                        ref = a
                        rows[f"{backend}_reference"] = a
                    rows[(backend, label)] = dict(compare_actions(a, ref), sha256=actions_hash(a)[:16], **json.loads(info))
            vs = compare_actions(rows["portable_reference"], rows["torch_reference"])
            report["policies"][name] = {
                "variants": [{"backend": b, "variant": lab, **v} for (b, lab), v in
                             ((k, v) for k, v in rows.items() if isinstance(k, tuple))],
                "portable_vs_torch": vs,
            }
    return report


def measure_episodes(episodes: int, seed: int) -> dict:
    """The ``episodes`` report: per policy and torch variant, the records that differ from the first variant's."""
    report: dict = {"episodes": episodes, "seed": seed, "policies": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in POLICIES.items():
            ref, rows = None, []
            for i, (label, extra, threads) in enumerate(TORCH_VARIANTS):
                out = Path(tmp) / f"{name}_{i}.json"
                if _run_child(["_episodes", "--policy", str(path), "--episodes", str(episodes), "--seed", str(seed),
                               "--out", str(out), "--threads", str(threads)],
                              dict(extra, BERRY_POLICY_BACKEND="torch")) is None and not out.exists():
                    rows.append({"variant": label, "status": "SIGILL: the CPU cannot run it"})
                    continue
                records = json.loads(out.read_text())
                ref = records if ref is None else ref
                rows.append({"variant": label, "records_differ": sum(a != b for a, b in zip(records, ref)),
                             "damage_free": sum(r["damage_free_success"] for r in records)})
                print(name, rows[-1], flush=True)
            report["policies"][name] = rows
    return report


def measure_bench(episodes: int, seed: int) -> dict:
    """The ``bench`` report: ``evaluate`` of each policy with each backend on the same seeds, in this process."""
    from agents.evaluation import evaluate, paired_comparison
    from agents.inference.portable import BACKEND_ENV

    report: dict = {"episodes": episodes, "seed": seed, "policies": {}}
    before = os.environ.get(BACKEND_ENV)
    try:
        for name, path in POLICIES.items():
            runs = {}
            for backend in ("torch", "portable"):
                os.environ[BACKEND_ENV] = backend
                runs[backend] = evaluate(str(path), ENV_ID, episodes, seed=seed, workers=1)
            t, p = runs["torch"]["episodes_detail"], runs["portable"]["episodes_detail"]
            report["policies"][name] = {
                "records_differ": sum(a != b for a, b in zip(t, p)),
                "outcome_differ": sum(a["damage_free_success"] != b["damage_free_success"] for a, b in zip(t, p)),
                "damage_free_torch": runs["torch"]["damage_free_success_rate"],
                "damage_free_portable": runs["portable"]["damage_free_success_rate"],
                "paired": paired_comparison(p, t),
            }
            print(name, report["policies"][name], flush=True)
    finally:
        if before is None:
            os.environ.pop(BACKEND_ENV, None)
        else:
            os.environ[BACKEND_ENV] = before
    return report


def measure_speed(calls: int) -> dict:
    """Microseconds per ``predict`` call (batch 1, median of 5 runs of ``calls`` calls) with each backend."""
    from agents.inference.algorithms import load_sb3_model
    from agents.inference.portable import PortablePolicy

    obs = collect_observations(calls)
    report = {}
    for name, path in POLICIES.items():
        model = load_sb3_model(str(path))
        row = {}
        for backend, policy in (("torch", model), ("portable", PortablePolicy(model))):
            for o in obs[:100]:
                policy.predict(o, deterministic=True)
            runs = []
            for _ in range(5):
                t0 = time.perf_counter()
                for o in obs:
                    policy.predict(o, deterministic=True)
                runs.append((time.perf_counter() - t0) / len(obs) * 1e6)
            row[backend] = float(np.median(runs))
        report[name] = row
        print(name, {k: f"{v:.1f} us" for k, v in row.items()}, flush=True)
    return report


def _table(report: dict) -> str:
    lines = []
    for name, r in report["policies"].items():
        lines += [f"\n{name} ({report['n_obs']} observations, each variant vs the first of its backend)\n",
                  ("| backend | variant | torch capability | actions differing | components differing | max abs "
                   "| max ulps | sha256 |"), "|---|---|---|---:|---:|---:|---:|---|"]
        for v in r["variants"]:
            if "status" in v:
                lines.append(f"| {v['backend']} | {v['variant']} | - | {v['status']} | | | | |")
                continue
            lines.append(f"| {v['backend']} | {v['variant']} | {v['capability']} | {v['obs_differ']} | "
                         f"{v['components_differ']} | {v['max_abs']:.3g} | {v['max_ulps']} | {v['sha256']} |")
        vs = r["portable_vs_torch"]
        lines.append(f"\nportable vs torch (native): {vs['obs_differ']} of {vs['n_obs']} actions differ, max abs "
                     f"{vs['max_abs']:.3g}, max {vs['max_ulps']} float32 ulps")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", choices=["actions", "episodes", "bench", "speed", "_actions", "_episodes"])
    ap.add_argument("--n-obs", type=int, default=3000)
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--json", default=None)
    ap.add_argument("--policy"), ap.add_argument("--backend"), ap.add_argument("--obs"), ap.add_argument("--out")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    if args.mode == "_actions":
        return _child_actions(args)
    if args.mode == "_episodes":
        return _child_episodes(args)
    if args.mode == "actions":
        report = measure_actions(args.n_obs)
        print(_table(report))
    elif args.mode == "episodes":
        report = measure_episodes(args.episodes or 20, 3_000_000 if args.seed is None else args.seed)
    elif args.mode == "bench":
        report = measure_bench(args.episodes or 50, 0 if args.seed is None else args.seed)
    else:
        report = measure_speed(args.calls)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
