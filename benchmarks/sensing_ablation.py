"""What the oracle's strategy picks on PickDense-v0 when it knows the target's position only as well
as a sensor does: the teacher of ``berry distill`` (``baselines.oracle.OraclePolicy`` with a
distillation config's ``teacher_options``) with an error added to its stop and cut aim
(its ``target_error`` hook), on validation seeds (3,000,000 and up: neither training, evaluation
nor benchmark seeds), each variant paired with the exact oracle.  It says how much of the oracle's
rate any student that aims by a given sensor could reach by following the oracle's strategy.

    python benchmarks/sensing_ablation.py [--episodes 100] [--seed 3000000] [--workers 2]
        [--config configs/distill/dagger_dense_camera.yaml] [--json out.json]

Variants: the exact position; a fixed error per episode, drawn N(0, sigma^2) per axis (sigma 1, 2
and 4 mm); the camera stream's error now, the latest reported detection's shoulder centre minus
the true one (``obs_mode="camera"``: what a student on the stream reads, with its latency, its
correlated error and its dropouts; the detections only, without the IR array's alignment); the
camera stream's detections so far averaged with weights (1 - hidden fraction)^2, as
``baseline-camera`` fuses them, minus the true centre now.  With
the exact position it also reports the stream's error along the oracle's own episodes: the
sideways error's median and 90th percentile [mm], the hidden fraction, and the share of steps
whose latest detection is older than 0.3 s.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

import berry_env  # noqa: F401
from agents.evaluation import format_paired, paired_comparison, run_episode, split_seeds
from agents.evaluation.stats import wilson_interval
from baselines.oracle import RECENT_DETECTION, camera_target_error
from berry_env import portable_math as pm
from berry_env.config import load_yaml
from berry_env.units import mm

ENV_ID = "berry_env/PickDense-v0"
VARIANTS = (("exact position", None), ("fixed error, sigma 1 mm", mm(1.0)), ("fixed error, sigma 2 mm", mm(2.0)),
            ("fixed error, sigma 4 mm", mm(4.0)), ("camera stream's latest detection", "camera"),
            ("camera stream's detections, fused", "camera-fused"),
            ("camera stream's latest detection until the fingers open, then exact", "camera-then-exact"),
            ("exact until the fingers open, then the camera stream's latest detection", "exact-then-camera"),
            ("both cameras: the container camera's detection where it has one from the last 0.3 s, else the "
             "platform camera's (the teacher option target_from: cameras)", "cameras"))
FUSION_POWER = 2.0
"""[-] a detection's weight in the fused variant, (1 - hidden fraction) ^ this: the weighting of
``baseline-camera`` (``camera_weight_power`` in configs/baseline.yaml)."""
OLD_DETECTION = RECENT_DETECTION  # [s] a detection older than this counts as stale in the statistics


class TargetError:
    """The ``target_error`` hook of one variant; it also records the camera stream's error at each
    call (world frame, [m]), the hidden fraction and the detection's age."""

    def __init__(self, env, kind) -> None:
        self.env, self.kind, self.rng = env, kind, None
        self.oracle = None  # the oracle it serves (its opened flag splits the two-phase variants)
        self._scene, self._fixed = None, np.zeros(3)
        self._fused_time, self._sum, self._weight = None, np.zeros(3), 0.0
        self.errors, self.hidden, self.ages, self.container_hidden, self.opened = [], [], [], [], []

    def camera_error(self) -> np.ndarray:
        w = self.env.unwrapped.world
        return self.env.unwrapped.camera_stream.latest.shoulder_centre - w.fruit_shoulder_centre(0)

    def __call__(self) -> np.ndarray:
        w = self.env.unwrapped.world
        if w.scene is not self._scene:  # a new episode: a new fixed error
            self._scene = w.scene
            if isinstance(self.kind, float):
                self._fixed = self.rng.normal(0.0, self.kind, 3)
            self._fused_time, self._sum, self._weight = None, np.zeros(3), 0.0
        if self.kind == "camera":
            return self.camera_error()
        if self.kind == "cameras":  # the teacher option target_from="cameras"
            return camera_target_error(self.env)
        if self.kind in ("camera-then-exact", "exact-then-camera"):
            use_camera = self.oracle._opened == (self.kind == "exact-then-camera")
            return self.camera_error() if use_camera else np.zeros(3)
        if self.kind == "camera-fused":
            latest = self.env.unwrapped.camera_stream.latest
            if latest.image_time != self._fused_time:  # a new detection: add it to the weighted mean
                self._fused_time = latest.image_time
                weight = float(pm.power(max(1.0 - latest.hidden, 0.0), FUSION_POWER))
                self._sum, self._weight = self._sum + weight * latest.shoulder_centre, self._weight + weight
            fused = self._sum / self._weight if self._weight > 0.0 else latest.shoulder_centre
            return fused - w.fruit_shoulder_centre(0)
        return self._fixed if isinstance(self.kind, float) else np.zeros(3)

    def record(self) -> None:
        stream = self.env.unwrapped.camera_stream
        self.errors.append(self.camera_error())
        self.hidden.append(stream.last_hidden)
        self.ages.append(stream.age(self.env.unwrapped.world.sim_time))
        self.container_hidden.append(self.env.unwrapped.container_stream.last_hidden)
        self.opened.append(bool(self.oracle._opened))


class _RecordingOracle:
    """The oracle, recording the stream's error before each action."""

    def __init__(self, oracle, hook: TargetError) -> None:
        self.oracle, self.hook = oracle, hook

    def reset(self, index: int = 0) -> None:
        self.oracle.reset(index)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        self.hook.record()
        return self.oracle.predict(observation, state, episode_start, deterministic)


def run_chunk(job: tuple) -> tuple[list[dict], dict]:
    """(records, stream statistics) of one variant on one chunk of seeds."""
    from baselines.oracle import OraclePolicy

    kind, seeds, teacher_options = job
    env = gym.make(ENV_ID, obs_mode="cameras")  # both streams; the platform stream and the physics as with "camera"
    hook = TargetError(env, kind)
    exact = kind is None
    oracle = OraclePolicy(env, **teacher_options, target_error=None if exact else hook)
    hook.oracle = oracle
    policy = _RecordingOracle(oracle, hook)
    records = []
    try:
        for s in seeds:
            hook.rng = np.random.default_rng(s)  # the fixed error of episode s, whatever the worker count
            records.append(run_episode(env, policy, s))
    finally:
        env.close()
    return records, {"errors": np.array(hook.errors), "hidden": np.array(hook.hidden), "ages": np.array(hook.ages),
                     "container_hidden": np.array(hook.container_hidden), "opened": np.array(hook.opened)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=3_000_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--config", default="configs/distill/dagger_dense_camera.yaml",
                        help="the distillation config whose teacher_options the oracle takes")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    options = dict(load_yaml(args.config).get("teacher_options", {}))
    seeds = list(range(args.seed, args.seed + args.episodes))
    t0 = time.time()
    rows, reference, stream = [], None, None
    with ProcessPoolExecutor(args.workers) as pool:
        for name, kind in VARIANTS:
            parts = list(pool.map(run_chunk, [(kind, chunk, options) for chunk in split_seeds(seeds, args.workers)]))
            records = [r for part, _ in parts for r in part]
            wins = sum(r["damage_free_success"] for r in records)
            row = {"variant": name, "damage_free": wins, "ci95": wilson_interval(wins, len(records))}
            if reference is None:
                reference = records
                stats = {k: np.concatenate([p[1][k] for p in parts])
                         for k in ("errors", "hidden", "ages", "container_hidden", "opened")}
                sideways = np.hypot(stats["errors"][:, 0], stats["errors"][:, 1]) * 1000.0
                stream = {"steps": int(len(sideways)), "sideways_error_median_mm": float(np.median(sideways)),
                          "sideways_error_p90_mm": float(np.percentile(sideways, 90)),
                          "vertical_error_median_mm": float(np.median(np.abs(stats["errors"][:, 2])) * 1000.0),
                          "hidden_mean": float(stats["hidden"].mean()),
                          "stale_share": float(np.mean(stats["ages"] > OLD_DETECTION)),
                          "container_hidden_closed": float(stats["container_hidden"][~stats["opened"]].mean()),
                          "container_hidden_open": float(stats["container_hidden"][stats["opened"]].mean())}
            else:
                row["vs_exact"] = paired_comparison(records, reference)
            rows.append(row)
    n = args.episodes
    print(f"\n{ENV_ID}, seeds {args.seed}..{args.seed + n - 1}, teacher options {options}, {time.time() - t0:.0f} s\n")
    print("| the oracle's target position | damage-free [95 % CI] | vs exact, paired |")
    print("|---|---:|---:|")
    for row in rows:
        vs = row.get("vs_exact")
        paired = format_paired(vs)
        lo, hi = row["ci95"]
        print(f"| {row['variant']} | {row['damage_free']}/{n} = {100.0 * row['damage_free'] / n:.1f} % "
              f"[{100 * lo:.1f}, {100 * hi:.1f}] | {paired} |")
    print(f"\nthe camera stream along the exact oracle's {stream['steps']} steps: sideways error median "
          f"{stream['sideways_error_median_mm']:.1f} mm, 90th percentile {stream['sideways_error_p90_mm']:.1f} mm; "
          f"vertical error median {stream['vertical_error_median_mm']:.1f} mm; hidden fraction mean "
          f"{stream['hidden_mean']:.2f}; latest detection older than {OLD_DETECTION} s on "
          f"{100 * stream['stale_share']:.0f} % of steps; the container camera's hidden fraction (its latest image) "
          f"mean {stream['container_hidden_closed']:.2f} before the fingers open, {stream['container_hidden_open']:.2f} after")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"episodes": n, "seed": args.seed, "teacher_options": options, "rows": rows, "stream": stream},
                      fh, indent=1)


if __name__ == "__main__":
    main()
