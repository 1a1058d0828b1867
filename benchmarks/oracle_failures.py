"""Where the privileged oracle misses in a cluster, and whether a scripted change of its strategy
at those moments picks more: the headroom that a policy correcting the oracle could find.

    python benchmarks/oracle_failures.py [--env ID] [--episodes 300] [--seed 3000000] [--workers 2]
                                         [--oracle truth|cameras] [--variants NAME ...] [--json out.json]

The oracle (``baselines.oracle.OraclePolicy``; ``--oracle truth``, the default: its defaults on
``obs_mode="privileged"``; ``--oracle cameras``: the camera student's teacher, ``oracle-cameras``'s
options ``CAMERAS_ORACLE_OPTIONS`` on ``obs_mode="cameras"``, aimed where the two cameras put the
target and backing off while both streams are lost) runs the episodes, and every episode
it does not pick without damage is put in one class (``MISS_CLASSES``), from the episode's record
and the oracle's flags when it ended:

* ``took a neighbour``: a berry other than the target went into the gripper;
* ``damaged the target``: the target was damaged (and no neighbour taken);
* ``time limit, never opened``: the closed fingers never settled at their stop below the target;
* ``time limit, backing off``: the episode ended while the oracle backed down from a target riding
  on the gripper;
* ``time limit, open below the cut``: open, rising to the cut, not backing off at the end (the
  rise and the back-off took turns);
* ``time limit, closed``: the fingers closed, never back within the cut tolerance of the aim;
* ``other``: anything else (a cut whose berry did not reach the container).

Each class also gets the median number of back-offs its episodes started, and the report says in
how many episodes the oracle backs off at all and how many of those it picks.  Then each scripted
variant of the oracle (``VARIANTS``, each a change aimed at one class) runs on the same episodes
and is compared with the oracle episode by episode (an exact paired test): a variant that picks no
more than the oracle shows that the class it aims at is not fixed by that change.  The variants
are diagnostics, not policies: the oracle stays as it is.  The default seeds are validation seeds
(3,000,000+), neither training nor bench seeds.

With ``--oracle cameras`` the same oracle aimed by the true target (``TRUTH_AIMED_OPTIONS``, the
teacher's tolerances without its camera aim and its back-off when lost) also runs the episodes, on
the same env, and each class of the teacher's misses says how many of its episodes that oracle
picks: the misses the cameras' reports cause.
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
from agents.evaluation import format_paired, paired_comparison, run_episode, split_seeds
from agents.inference.scripted import CAMERAS_ORACLE_OPTIONS
from baselines.oracle import DEFAULT_MARGIN, OraclePolicy
from berry_env.units import mm

VALIDATION_SEED = 3_000_000
"""The first validation seed (neither training, held-out evaluation nor bench seeds)."""

MISS_CLASSES = ("took a neighbour", "damaged the target", "time limit, never opened", "time limit, backing off",
                "time limit, open below the cut", "time limit, closed", "other")
"""The classes of a miss, in the order they are tested (the first that fits)."""

LATE_S = 4.0
"""[s] the ``late-opening`` variant's wait (ours: a quarter of PickDense's 15 s limit, leaving most of
it for the rise and the cut)."""
LATE_HOLD_TOLERANCE = mm(10.0)
"""[m] the ``late-opening`` variant's hold tolerance once late (ours: a round figure above the
oracle's 3 mm; the variant is a diagnostic, not tuned)."""
WIDER_MARGIN = DEFAULT_MARGIN + mm(2.0)
"""[m] the ``wider-after-backoff`` variant's opening margin after its first back-off (ours: the
next margin of the oracle's own margin sweep, ``baselines.oracle.DEFAULT_MARGIN``)."""


ORACLES = {"truth": ("privileged", {}), "cameras": ("cameras", CAMERAS_ORACLE_OPTIONS)}
"""``--oracle``'s values: each oracle's ``obs_mode`` and options."""

TRUTH_AIMED_OPTIONS = {k: v for k, v in CAMERAS_ORACLE_OPTIONS.items() if k in ("hold_tolerance", "cut_tolerance")}
"""The options of the camera teacher's twin aimed by the true target (``--oracle cameras``)."""

RETRY_BACKOFFS = 3
"""[-] the ``retry-after-backoffs`` variant's back-offs before it starts over (ours: a target that
rode up on the gripper three times is taken as wedged, not as passing; chosen of 2 and 3 on the
camera teacher's validation seeds 3,000,000-099, before the variant's run on seeds 3,000,300-599 in
docs/experiments.md, "Where the teacher aimed by the cameras misses", where it picks 252 of 300
against the teacher's 245, p = 0.092; a diagnostic, not tuned further)."""


class RecordingOracle(OraclePolicy):
    """The oracle, counting the back-offs it starts and keeping its flags after each step."""

    def __init__(self, env, **options) -> None:
        super().__init__(env, **options)
        self.reset()

    def reset(self, index: int = 0) -> None:
        super().reset(index)
        self.backoffs = 0
        self.last_flags = np.zeros(3, dtype=np.float32)

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        was_backing = self._backing
        action, state = super().predict(observation, state, episode_start, deterministic)
        if self._backing and not was_backing:
            self.backoffs += 1
        self.last_flags = self.flags()
        return action, state


class LateOpening(RecordingOracle):
    """Aimed at ``never opened``: after ``LATE_S`` without opening, the closed tips count as at their
    stop within ``LATE_HOLD_TOLERANCE`` instead of the oracle's 3 mm."""

    def __init__(self, env, **options) -> None:
        super().__init__(env, **options)
        self._default_hold = self.hold_tolerance

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        late = self.env.unwrapped.world.sim_time > LATE_S
        self.hold_tolerance = LATE_HOLD_TOLERANCE if late else self._default_hold
        return super().predict(observation, state, episode_start, deterministic)


class RecentreWhileBacking(RecordingOracle):
    """Aimed at the back-off classes: while backing down, keep moving sideways onto the cut aim (the
    oracle backs down with no sideways motion)."""

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        action, state = super().predict(observation, state, episode_start, deterministic)
        if self._backing:
            err = self.cut_aim() - self.env.unwrapped.world.mount_position()
            action[:2] = self._velocity_command(err)[:2]
        return action, state


class WiderAfterBackoff(RecordingOracle):
    """Aimed at the back-off classes: after the first back-off, open ``WIDER_MARGIN`` beyond the
    shoulder radius instead of ``DEFAULT_MARGIN`` (a target wedged on a finger gets a wider mouth)."""

    def reset(self, index: int = 0) -> None:
        super().reset(index)
        self.margin = DEFAULT_MARGIN

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        self.margin = WIDER_MARGIN if self.backoffs else DEFAULT_MARGIN
        return super().predict(observation, state, episode_start, deterministic)


class RetryAfterBackoffs(RecordingOracle):
    """Aimed at the back-off classes: on its ``RETRY_BACKOFFS``-th back-off since the last start, close
    the fingers and go back to the stop below the target, a fresh approach (the oracle keeps backing
    off and rising again)."""

    def reset(self, index: int = 0) -> None:
        super().reset(index)
        self.since_start = 0

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        before = self.backoffs
        action, state = super().predict(observation, state, episode_start, deterministic)
        if self.backoffs > before:
            self.since_start += 1
            if self.since_start >= RETRY_BACKOFFS:
                self.since_start = 0
                self._opened = self._backing = False
                action[3] = action[4] = -1.0  # close, no cut
        return action, state


class IRCentredRise(RecordingOracle):
    """Aimed at the back-off classes under camera aim: with the fingers open and rising (not closing,
    not backing off), move sideways onto the section the IR sensors locate (Eq. 5-9; the paper's
    alignment, Eq. 10, centres on it) wherever they give a valid one, instead of onto the aim; the
    height still comes from the aim."""

    def __init__(self, env, **options) -> None:
        from agents.inference.scripted import baseline_policy

        super().__init__(env, **options)
        self._ir = baseline_policy(env)  # the paper's controller, for its IR section estimate

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        action, state = super().predict(observation, state, episode_start, deterministic)
        lost = self.back_off_when_lost and self._streams_lost()
        if self._opened and not (self._closing or self._backing or lost):
            est, _, _ = self._ir.sense(np.asarray(observation, dtype=np.float64))
            if est.valid:
                rise = self.cut_aim()[2] - self.env.unwrapped.world.mount_position()[2]
                action[:3] = self._velocity_command(np.array([est.offset_x, est.offset_y, rise]))
        return action, state


VARIANTS = {"late-opening": LateOpening, "recentre-while-backing": RecentreWhileBacking,
            "wider-after-backoff": WiderAfterBackoff, "retry-after-backoffs": RetryAfterBackoffs,
            "ir-centred-rise": IRCentredRise}
"""The scripted variants of the oracle, by name."""


def classify(record: dict, flags: np.ndarray) -> str | None:
    """The miss class (``MISS_CLASSES``) of an episode's record and the oracle's flags (opened,
    backing, closing) at its end; None for a damage-free pick."""
    if record["damage_free_success"]:
        return None
    if record["wrong"]:
        return "took a neighbour"
    if record["damaged"]:
        return "damaged the target"
    if not record["picked"]:
        opened, backing, closing = (bool(f) for f in flags)
        if not opened:
            return "time limit, never opened"
        if closing:
            return "time limit, closed"
        return "time limit, backing off" if backing else "time limit, open below the cut"
    return "other"


def _run(job: tuple) -> list[dict]:
    """The episodes ``seeds`` of one policy (``name``: "oracle", "truth-aimed" or a ``VARIANTS`` key)
    of the oracle ``oracle`` (an ``ORACLES`` key), each record with its miss class and back-off count."""
    env_id, seeds, name, oracle = job
    obs_mode, options = ORACLES[oracle]
    env = gym.make(env_id, obs_mode=obs_mode)
    try:
        if name == "truth-aimed":
            policy = RecordingOracle(env, **TRUTH_AIMED_OPTIONS)
        else:
            policy = (RecordingOracle if name == "oracle" else VARIANTS[name])(env, **options)
        out = []
        for s in seeds:
            rec = run_episode(env, policy, s)
            rec["miss"] = classify(rec, policy.last_flags)
            rec["backoffs"] = policy.backoffs
            out.append(rec)
        return out
    finally:
        env.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="berry_env/PickDense-v0")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--oracle", default="truth", choices=sorted(ORACLES))
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), help=f"of {sorted(VARIANTS)}")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    for v in args.variants:
        if v not in VARIANTS:
            raise SystemExit(f"--variants: unknown variant {v!r}, expected some of {sorted(VARIANTS)}")
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be at least 1, got {args.episodes}")
    if args.workers < 1:
        raise SystemExit(f"--workers must be at least 1, got {args.workers}")
    seeds = list(range(args.seed, args.seed + args.episodes))
    names = ["oracle", *(["truth-aimed"] if args.oracle == "cameras" else []), *args.variants]
    chunks = split_seeds(seeds, args.workers)
    t0 = time.time()
    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with ctx.Pool(args.workers) as pool:
        parts = pool.map(_run, [(args.env, c, n, args.oracle) for n in names for c in chunks])
    records = {n: [r for part in parts[i * len(chunks):(i + 1) * len(chunks)] for r in part]
               for i, n in enumerate(names)}
    oracle = records["oracle"]
    truth = {r["seed"]: r["damage_free_success"] for r in records.get("truth-aimed", [])}
    print(f"`python benchmarks/oracle_failures.py --env {args.env} --episodes {args.episodes} --seed {args.seed} "
          f"--oracle {args.oracle}`: {time.time() - t0:.0f} s\n")
    picks = sum(r["damage_free_success"] for r in oracle)
    backing = [r for r in oracle if r["backoffs"]]
    backing_picks = sum(r["damage_free_success"] for r in backing)
    print(f"The oracle picks {picks} of {len(oracle)} without damage. It backs off at least once in "
          f"{len(backing)} episodes and picks {backing_picks} of them.", end="")
    if truth:
        truth_picks = sum(truth.values())
        print(f" Aimed by the truth on the same episodes it picks {truth_picks}.", end="")
    print(" Its misses:\n")
    print("| miss | episodes | back-offs started, median |" + (" aimed by the truth, picked |" if truth else ""))
    print("|---|---:|---:|" + ("---:|" if truth else ""))
    classes = []
    for m in MISS_CLASSES:
        eps = [r for r in oracle if r["miss"] == m]
        med = float(np.median([r["backoffs"] for r in eps])) if eps else None
        row = {"miss": m, "episodes": len(eps), "median_backoffs": med}
        line = f"| {m} | {len(eps)} | {'-' if med is None else f'{med:g}'} |"
        if truth:
            row["truth_aimed_picked"] = sum(truth[r["seed"]] for r in eps)
            line += f" {row['truth_aimed_picked']} |"
        classes.append(row)
        print(line)
    print("\n| variant | damage-free | vs the oracle, paired | misses left by class |")
    print("|---|---:|---:|---|")
    variants = []
    for n in args.variants:
        recs = records[n]
        k = sum(r["damage_free_success"] for r in recs)
        c = paired_comparison(recs, oracle)
        left = {m: sum(1 for r in recs if r["miss"] == m) for m in MISS_CLASSES}
        variants.append({"variant": n, "damage_free": k, "episodes": len(recs), "vs_oracle": c, "misses": left})
        shown = ", ".join(f"{m} {v}" for m, v in left.items() if v)
        print(f"| {n} | {k}/{len(recs)} = {k / len(recs):.1%} | {format_paired(c)} | {shown or '-'} |")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "env_id": args.env, "seed": args.seed, "episodes": args.episodes, "oracle": args.oracle,
            "oracle_damage_free": picks, "truth_aimed_damage_free": sum(truth.values()) if truth else None,
            "episodes_backing_off": len(backing), "backing_off_damage_free": backing_picks,
            "misses": classes, "variants": variants,
            "oracle_records": [{k: r[k] for k in ("seed", "damage_free_success", "miss", "backoffs", "episode_hash")}
                               for r in oracle],
        }, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
