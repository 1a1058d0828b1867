"""Do fixed-seed episodes give the same bits whatever SIMD code NumPy and OpenBLAS pick?

Each variant runs every case (every env id with seeded random actions, the paper's controller and
the privileged oracle) in a fresh process with one setting changed, hashes each episode
(``berry_env.fingerprint``: observations, rewards, flags, infos, the actions, the world's end
state), and the hashes are compared with the process that changed nothing and with the golden
hashes committed in ``tests/data/episode_hashes.json``.  The variants:

* ``native``: nothing changed.
* ``numpy-baseline``: ``NPY_DISABLE_CPU_FEATURES`` switches off every SIMD level NumPy would
  dispatch to above its baseline (on x86-64: ``X86_V3`` = AVX2/FMA3, ``X86_V4`` = AVX-512), so its
  ufuncs run their baseline (SSE4.2) loops.
* ``openblas-<kernel>``: ``OPENBLAS_CORETYPE`` picks another OpenBLAS kernel family that this CPU
  can run (Prescott, Sandybridge, Haswell, SkylakeX where AVX-512 is there).
* ``torch-kernels``: torch's and MKL's kernels switched to their generic ones
  (``ATEN_CPU_CAPABILITY=default``, ``MKL_CBWR=COMPATIBLE``, one thread): they change the last bits
  of torch's own ``predict``, not the evaluator's portable inference (``agents/inference/portable.py``).
* ``perturbed-math``: NumPy's SIMD-dispatched transcendental functions (``np.sin``, ``np.exp``,
  ``np.arctan2``, ``np.tanh``, ...) and its BLAS-backed or SIMD-summed products (``np.dot``,
  ``np.matmul``, ``np.einsum``, ``np.linalg.norm``, ...) are replaced by versions whose results are
  one ULP off: a CPU that rounds them differently.  An episode that does not depend on them keeps
  its hash.
* ``glibc-baseline`` (informative): ``GLIBC_TUNABLES`` hides AVX, AVX2 and FMA from the C
  library, so its ``sin``, ``exp``, ``pow``, ... run their SSE2 versions, as on an x86-64 CPU
  without FMA (made before 2012-2013).  PyBullet's physics calls those functions itself, so such
  a CPU gives other episodes; this variant shows it and does not count as a failure.

    python benchmarks/cpu_variants.py                 # every variant, a table
    python benchmarks/cpu_variants.py --write-golden  # rewrite tests/data/episode_hashes.json

Exit status 1 if any variant or the golden file disagrees.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from berry_env.portable_math import CPU_DEPENDENT_NUMPY

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "episode_hashes.json"
MAX_STEPS = 150
"""Steps per episode at most (the controller's and the oracle's Pick episodes end sooner; a
random episode or a Harvest row is cut there): enough for contacts, cuts and tears to happen."""


GATED_SEED = 10
"""A PickDense seed in whose episode the oracle backs off within ``MAX_STEPS`` (with
``obs_mode="privileged"``: once, from its 50th step, and then picks at its 95th on the realistic
camera model; five times from its 57th on the ideal one), so that a residual policy gated on the
oracle's first back-off (``agents.inference.residual``) acts in it."""


def policy_zips() -> list[Path]:
    """The SB3 policies the golden cases play, in the order of their file names: the shipped ones
    (``agents/policies/*.zip``) and the residual test policies (``tests/data/policies/*.zip``: PPO
    and TQC corrections of the paper's controller, the residual code path on its default gate)."""
    zips = [*(ROOT / "agents" / "policies").glob("*.zip"), *(ROOT / "tests" / "data" / "policies").glob("*.zip")]
    return sorted(zips, key=lambda path: path.name)


def cases() -> list[dict]:
    """The episodes every variant runs: each id with seeded random actions that never cut (two
    seeds, ``MAX_STEPS`` steps of pushing through the plant) and with its scripted controller;
    each Pick id with the oracle; PickDense with each policy of :func:`policy_zips` (played
    through the evaluator's default, CPU-independent inference, on the observation its config
    names; a gated residual policy also on ``GATED_SEED``, a student handed over to the paper's
    alignment also on PickIsolated, where it hands over within the first 50 steps) and with the
    depth, privileged and two-camera observations; and a few of them under the ideal camera model."""
    import berry_env

    out = []
    for env_id in berry_env.ENV_IDS:
        for seed in (0, 1):
            out.append({"env_id": env_id, "policy": "random-no-cut", "seed": seed, "env_kwargs": {}})
        out.append({"env_id": env_id, "policy": "baseline", "seed": 2, "env_kwargs": {}})
        if env_id in berry_env.PICK_ENV_IDS:
            out.append({"env_id": env_id, "policy": "oracle", "seed": 3, "env_kwargs": {}})
    from agents.inference.algorithms import model_config
    from agents.inference.registry import resolve_policy

    dense = "berry_env/PickDense-v0"
    for k, zip_path in enumerate(policy_zips()):
        name = str(zip_path.relative_to(ROOT))  # on the observation its config names
        kwargs = resolve_policy(name).env_kwargs
        saved = model_config(str(zip_path))
        gated = saved.get("residual_gate", "always") != "always"
        for seed in (6 + k, GATED_SEED) if gated else (6 + k,):  # a gated policy also where its gate opens
            out.append({"env_id": dense, "policy": name, "seed": seed, "env_kwargs": kwargs})
        if saved.get("handover", "none") != "none":  # a student handed over: also where it hands over early
            out.append({"env_id": "berry_env/PickIsolated-v0", "policy": name, "seed": 6 + k, "env_kwargs": kwargs})
    out.append({"env_id": dense, "policy": "random-no-cut", "seed": 4, "env_kwargs": {"obs_mode": "depth"}})
    out.append({"env_id": dense, "policy": "oracle", "seed": 5, "env_kwargs": {"obs_mode": "privileged"}})
    out.append({"env_id": dense, "policy": "oracle", "seed": 5, "env_kwargs": {"obs_mode": "cameras"}})
    # the ideal camera model: episodes that must hash as they did before the realistic model
    # existed (tests/data/episode_hashes_ideal.json; tests/test_camera_model.py)
    for env_id in berry_env.ENV_IDS:
        out.append({"env_id": env_id, "policy": "baseline", "seed": 2, "env_kwargs": {"camera_model": "ideal"}})
    out.append({"env_id": dense, "policy": "oracle", "seed": 5, "env_kwargs": {"obs_mode": "cameras", "camera_model": "ideal"}})
    out.append({"env_id": dense, "policy": "random-no-cut", "seed": 0, "env_kwargs": {"camera_model": "ideal"}})
    return out


def case_name(case: dict) -> str:
    kwargs = "".join(f" {k}={v}" for k, v in sorted(case["env_kwargs"].items()))
    return f"{case['env_id']} {case['policy']} seed {case['seed']}{kwargs}"


def _one_ulp_off(fn):
    """``fn`` with its float results moved one ULP towards +inf."""
    import numpy as np

    def wrapped(*args, **kwargs):
        out = fn(*args, **kwargs)
        arr = np.asarray(out)
        if arr.dtype.kind != "f":
            return out
        moved = np.nextafter(arr, np.inf)
        return moved.item() if np.ndim(out) == 0 and not isinstance(out, np.ndarray) else moved

    return wrapped


PERTURBED = tuple(CPU_DEPENDENT_NUMPY)
"""The NumPy functions ``perturbed-math`` moves one ULP off (and ``np.linalg.norm``): those episode code
must not call (``berry_env.portable_math.CPU_DEPENDENT_NUMPY``)."""


def perturb_numpy(names: list[str] | None = None) -> None:
    """Replace the ``PERTURBED`` functions and ``np.linalg.norm`` (or only ``names`` of them, e.g.
    ``["dot", "linalg.norm"]``) with one-ULP-off versions."""
    import numpy as np

    for name in names or [*PERTURBED, "linalg.norm"]:
        if name == "linalg.norm":
            np.linalg.norm = _one_ulp_off(np.linalg.norm)
        elif name in PERTURBED:
            setattr(np, name, _one_ulp_off(getattr(np, name)))
        else:
            raise ValueError(f"--perturb-only: {name!r} is not one of {[*PERTURBED, 'linalg.norm']}")


class RandomNoCut:
    """Uniform random actions from the env's action space (seeded by the caller through it) with
    every command from index 4 on (cut; Harvest: travel, empty) held at -1."""

    def __init__(self, env) -> None:
        self.env = env

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        action = self.env.action_space.sample()
        action[4:] = -1.0
        return action, state


def run_cases(selected: list[dict]) -> dict[str, dict]:
    """Run each case in this process: its hash, steps and whether the target was picked."""
    import gymnasium as gym

    import berry_env  # noqa: F401
    from agents.inference.registry import make_policy
    from berry_env.fingerprint import run_fingerprinted

    out = {}
    for case in selected:
        env = gym.make(case["env_id"], **case["env_kwargs"])
        try:
            env.action_space.seed(case["seed"])
            spec = str(ROOT / case["policy"]) if case["policy"].endswith(".zip") else case["policy"]
            policy = RandomNoCut(env) if spec == "random-no-cut" else make_policy(spec, env)
            if hasattr(policy, "reset"):
                policy.reset(0)
            digest, info, steps = run_fingerprinted(env, policy, case["seed"], MAX_STEPS)
        finally:
            env.close()
        out[case_name(case)] = {"hash": digest, "steps": steps, "is_success": bool(info["is_success"])}
    return out


UFUNC_INPUTS = 200_000
"""Seeded inputs per function of ``ufunc_disagreement``."""


def ufunc_disagreement(save_libm: str | None = None) -> dict[str, int]:
    """How many of ``UFUNC_INPUTS`` seeded float64 inputs each NumPy function gives other bits for
    than Python's ``math`` (the C library's scalar function), in this process: 0 where NumPy runs
    the C library's function, more where it runs SIMD code of its own (which depends on the SIMD
    level it dispatched to).  ``save_libm``: also save the C library's results to this ``.npz``
    file (to compare them across processes)."""
    import math

    import numpy as np

    rng = np.random.default_rng(0)
    x = rng.uniform(-10.0, 10.0, UFUNC_INPUTS)
    p = rng.uniform(0.01, 3.0, UFUNC_INPUTS)
    xs, ps = x.tolist(), p.tolist()
    unary = {"sin": (np.sin, math.sin, x, xs), "cos": (np.cos, math.cos, x, xs), "tan": (np.tan, math.tan, x, xs),
             "exp": (np.exp, math.exp, x, xs), "log": (np.log, math.log, p, ps), "tanh": (np.tanh, math.tanh, x, xs),
             "arctan": (np.arctan, math.atan, x, xs), "arccos": (np.arccos, math.acos, x / 10.0, (x / 10.0).tolist()),
             "expm1": (np.expm1, math.expm1, x, xs), "log1p": (np.log1p, math.log1p, p, ps)}
    out, libm = {}, {}
    for name, (ours, ref, arr, values) in unary.items():
        libm[name] = np.array([ref(v) for v in values])
        out[name] = int((ours(arr) != libm[name]).sum())
    libm["arctan2"] = np.array([math.atan2(a, b) for a, b in zip(xs, ps)])
    out["arctan2"] = int((np.arctan2(x, p) != libm["arctan2"]).sum())
    libm["power"] = np.array([math.pow(v, 3.5) for v in ps])
    out["power"] = int((np.power(p, 3.5) != libm["power"]).sum())
    if save_libm:
        np.savez(save_libm, **libm)
    return out


def _cpu_flags() -> set[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def variants() -> dict[str, dict]:
    """Variant name -> its extra environment variables and flags (see the module docstring); only
    those this machine can run (OpenBLAS kernels its CPU supports; the x86 ones on x86-64)."""
    out: dict[str, dict] = {"native": {"env": {}}}
    if platform.machine() in ("x86_64", "AMD64"):
        out["numpy-baseline"] = {"env": {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"}}
        flags = _cpu_flags()
        kernels = ["Prescott"] + (["Sandybridge"] if "avx" in flags else []) \
            + (["Haswell"] if {"avx2", "fma"} <= flags else []) + (["SkylakeX"] if "avx512f" in flags else [])
        for k in kernels:
            out[f"openblas-{k}"] = {"env": {"OPENBLAS_CORETYPE": k}}
        out["torch-kernels"] = {"env": {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE",
                                        "OMP_NUM_THREADS": "1"}}
        out["glibc-baseline"] = {"env": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX_Usable,-AVX2_Usable,-FMA_Usable,"
                                                            "-AVX,-AVX2,-FMA,-FMA4"}, "informative": True}
    out["perturbed-math"] = {"env": {}, "args": ["--perturb"]}
    return out


def _ufunc_table() -> int:
    """Print ``ufunc_disagreement`` unchanged and at NumPy's baseline SIMD level, and how many of the
    C library's own results change with its SSE2 versions (``glibc-baseline``) (``--ufuncs``)."""
    import numpy as np

    chosen = {k: v for k, v in variants().items() if k in ("native", "numpy-baseline", "glibc-baseline")}
    with tempfile.TemporaryDirectory() as tmp:
        runs = {name: run_variant(name, {**spec, "args": ["--ufuncs"]}, key="ufuncs", workdir=tmp)
                for name, spec in chosen.items()}
        libm = {name: dict(np.load(r["libm"])) for name, r in runs.items()}
    print(f"machine: {json.dumps(machine_description())}\n")
    print(f"Of {UFUNC_INPUTS:,} seeded float64 inputs: how many NumPy gives other bits for than the C "
          "library, at its full SIMD level and at its baseline; how many the C library itself gives "
          "other bits for with its SSE2 versions than with its FMA ones:\n")
    names = [n for n in ("native", "numpy-baseline") if n in runs]
    print("| function | " + " | ".join(f"NumPy vs C library, {n}" for n in names)
          + (" | C library, glibc-baseline vs native |" if "glibc-baseline" in runs else " |"))
    print("|---|" + "---:|" * (len(names) + ("glibc-baseline" in runs)))
    for fn in runs["native"]["counts"]:
        cells = [str(runs[n]["counts"][fn]) for n in names]
        if "glibc-baseline" in runs:
            cells.append(str(int((libm["glibc-baseline"][fn] != libm["native"][fn]).sum())))
        print(f"| {fn} | " + " | ".join(cells) + " |")
    return 0


def run_variant(name: str, spec: dict, timeout: float = 900.0, key: str = "cases", workdir: str | None = None) -> dict:
    """Run every case (or what ``spec["args"]`` asks for) in a fresh process under variant ``name``;
    the worker's ``key`` entry (the cases' results by case name).  ``workdir``: where the worker
    writes (default: a temporary folder removed afterwards)."""
    with contextlib.nullcontext(workdir) if workdir else tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / f"{name}.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(out), *spec.get("args", [])]
        proc = subprocess.run(cmd, env=_variant_env(spec), cwd=ROOT, capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(f"variant {name} failed (exit {proc.returncode}): {proc.stderr[-3000:]}")
        return json.loads(out.read_text())[key]


def run_variants(chosen: dict[str, dict], workers: int = 1) -> tuple[dict, dict]:
    """Every variant of ``chosen`` (name -> spec) by :func:`run_variant`, ``workers`` at a time (each
    in its own process and folder): (results by name, wall seconds by name)."""
    from concurrent.futures import ThreadPoolExecutor

    def timed(item):
        t0 = time.perf_counter()
        return run_variant(*item), time.perf_counter() - t0

    with ThreadPoolExecutor(max_workers=workers) as pool:
        done = dict(zip(chosen, pool.map(timed, chosen.items())))
    return {name: r for name, (r, _) in done.items()}, {name: t for name, (_, t) in done.items()}


def _variant_env(spec: dict) -> dict:
    """This process's environment with the variables that pick kernels removed, then ``spec``'s set."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "GLIBC_TUNABLES", "ATEN_CPU_CAPABILITY",
                        "MKL_CBWR", "BERRY_POLICY_BACKEND")}
    env.update(spec["env"])
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def machine_description() -> dict:
    """What this run's numbers depend on: the CPU, NumPy's SIMD levels and OpenBLAS kernel, and
    the versions of Python, NumPy, PyBullet and the C library."""
    from importlib.metadata import version

    import numpy as np

    info = {"machine": platform.machine(), "python": platform.python_version(), "numpy": np.__version__,
            "pybullet": version("pybullet"), "libc": " ".join(platform.libc_ver())}
    try:
        from numpy._core._multiarray_umath import __cpu_features__, __cpu_dispatch__

        info["numpy_simd"] = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    except ImportError:  # pragma: no cover - another NumPy layout
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [f"{p.get('internal_api')} {p.get('architecture')}" for p in threadpool_info()
                        if p.get("user_api") == "blas"]
    except ImportError:
        pass
    return info


def compare(results: dict[str, dict[str, dict]], golden: dict[str, dict] | None,
            informative: tuple[str, ...] = ()) -> list[str]:
    """The disagreements: each variant's case whose hash differs from ``native``'s or from the golden
    file's, as sentences (the variants in ``informative`` left out)."""
    problems = []
    native = results["native"]
    for name, cases_ in results.items():
        if name in informative:
            continue
        for case, r in cases_.items():
            if name != "native" and r["hash"] != native[case]["hash"]:
                problems.append(f"{case}: variant {name} gives another episode than the unchanged process "
                                f"({r['hash'][:12]} against {native[case]['hash'][:12]})")
    if golden is not None:
        for case, g in golden.items():
            r = native.get(case)
            if r is None:
                problems.append(f"{case}: in the golden file but not run")
            elif r["hash"] != g["hash"]:
                problems.append(f"{case}: this machine gives another episode than the golden hash "
                                f"({r['hash'][:12]} against {g['hash'][:12]}; {r['steps']} steps against {g['steps']})")
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--perturb", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--perturb-only", action="append", metavar="NAME",
                        help="add a variant that moves only this NumPy function one ULP off (repeatable; "
                             "e.g. sin, dot, linalg.norm): which functions do the episodes depend on?")
    parser.add_argument("--variant", action="append", help="run only these variants (repeatable)")
    parser.add_argument("--ufuncs", action="store_true",
                        help="instead: how often NumPy's float64 functions disagree with the C library's, "
                             "at NumPy's full SIMD level and at its baseline")
    parser.add_argument("--write-golden", action="store_true", help=f"write the native hashes to {GOLDEN}")
    parser.add_argument("--json", help="write every variant's hashes and the disagreements to this file")
    args = parser.parse_args(argv)
    if args.worker:
        if args.perturb:
            perturb_numpy(args.perturb_only)
        if args.ufuncs:
            counts = ufunc_disagreement(str(Path(args.worker).with_suffix(".npz")))
            Path(args.worker).write_text(json.dumps({"ufuncs": {"counts": counts,
                                                                "libm": str(Path(args.worker).with_suffix(".npz"))},
                                                     "machine": machine_description()}))
            return 0
        Path(args.worker).write_text(json.dumps({"cases": run_cases(cases()), "machine": machine_description()}))
        return 0
    if args.ufuncs:
        return _ufunc_table()
    chosen = {k: v for k, v in variants().items() if not args.variant or k in args.variant or k == "native"}
    for name in args.perturb_only or []:
        chosen[f"perturbed-{name}"] = {"env": {}, "args": ["--perturb", "--perturb-only", name]}
    results, seconds = run_variants(chosen)
    golden = json.loads(GOLDEN.read_text())["cases"] if GOLDEN.exists() and not args.write_golden else None
    informative = tuple(k for k, v in chosen.items() if v.get("informative"))
    problems = compare(results, golden, informative)
    machine = machine_description()
    print(f"machine: {json.dumps(machine)}\n")
    print("| variant | cases | same as unchanged | same as golden | wall [s] |")
    print("|---|---:|---:|---:|---:|")
    for name, cases_ in results.items():
        same = sum(r["hash"] == results["native"][c]["hash"] for c, r in cases_.items())
        gold = "-" if golden is None else str(sum(golden.get(c, {}).get("hash") == r["hash"] for c, r in cases_.items()))
        label = f"{name} (informative)" if name in informative else name
        print(f"| {label} | {len(cases_)} | {same} | {gold} | {seconds[name]:.1f} |")
    for p in problems:
        print(f"- {p}")
    if args.write_golden:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps({"command": "python benchmarks/cpu_variants.py --write-golden",
                                      "machine": machine, "cases": results["native"]}, indent=1) + "\n")
        print(f"\nwrote {GOLDEN}")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine, "results": results, "problems": problems,
                                               "seconds": seconds}, indent=1))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
