"""The ``berry`` command line.

``berry demo`` runs the gripper's models end to end on built-in defaults: the
kinematics (Eq. 1-4), the IR chain with and without the sunlight filter
(Fig. 5), section localisation (Eq. 5-9) of berries placed off-centre, and the
stem-length correction (Eq. 11-13); then a few episodes of every Pick env.
``berry episodes`` runs only the episodes, ``berry record`` saves one as a GIF
or MP4.  Subcommands that need torch or stable-baselines3 import them only
when they run.  Policies are named as ``agents.registry`` names them.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np


def _demo(args: argparse.Namespace) -> int:
    from berry_env import portable_math as pm
    from berry_env.gripper import DEFAULT_GEOMETRY as G
    from berry_env.gripper import cutter_angle, finger_angle, opening_radius, servo_angle_for_opening
    from berry_env.perception import (
        DEFAULT_IR_SPEC,
        AmbientLight,
        IRCalibration,
        locate_section,
        read_counts,
        section_height,
        stem_offset_z,
    )
    from berry_env.units import deg, mm, to_deg, to_mm

    rng = np.random.default_rng(args.seed)
    print("## Kinematics (Eq. 1-4): servo angle -> finger angle, opening radius, cutter angle\n")
    print("| phi [deg] | theta [deg] | r [mm] | beta [deg] |")
    print("|---:|---:|---:|---:|")
    for phi_deg in (-30, -15, 0, 5, 10, 15, 20, 25, 28.3):
        phi = deg(phi_deg)
        print(
            f"| {phi_deg:6.1f} | {to_deg(finger_angle(phi)):6.2f} | {to_mm(opening_radius(phi)):6.2f} "
            f"| {to_deg(cutter_angle(phi)):6.2f} |"
        )

    print("\n## IR sensing under changing sunlight (Fig. 5), berry at 12 mm, 10 s at 50 ms\n")
    cal = IRCalibration.measure(rng)
    for led_filter in (True, False):
        sun = AmbientLight(mean_level=0.4, level_std=0.25, time_constant=1.5)
        sun.reset(rng)
        est = []
        for _ in range(200):
            on = sun.advance(DEFAULT_IR_SPEC.sample_period, rng)
            off = sun.advance(DEFAULT_IR_SPEC.led_period, rng)
            est.append(cal.distance(float(read_counts(mm(12), 1.0, on, off, rng, led_filter))))
        est = np.array(est)
        print(
            f"- LED filter {'on ' if led_filter else 'off'}: distance read {to_mm(np.mean(est)):6.2f} "
            f"+/- {to_mm(np.std(est)):5.2f} mm (truth 12.00 mm)"
        )

    print("\n## Section localisation (Eq. 5-9) through the full sensor chain\n")
    print("| D_max [mm] | true offset (x, y) [mm] | estimate (x, y) [mm] | D_sec est. [mm] | offset_z for 10 mm stem [mm] |")
    print("|---:|---|---|---:|---:|")
    for _ in range(args.berries):
        dmax = rng.uniform(mm(22), mm(45))
        opening = min(dmax / 2 + mm(6), G.max_opening_radius)
        theta = finger_angle(servo_angle_for_opening(opening))
        ring = G.joint_circle_radius - G.ir_mount_distance * math.cos(theta)
        section = 0.8 * dmax
        off_r = rng.uniform(0, 0.5) * (opening - section / 2)
        ang = rng.uniform(0, 2 * math.pi)
        cx, cy = off_r * math.cos(ang), off_r * math.sin(ang)
        mdp = []
        for az in G.ir_sensor_azimuths:
            u = np.array([math.cos(az), math.sin(az)])
            w = ring * u - np.array([cx, cy])
            b, c = -2 * pm.dot(w, u), pm.dot(w, w) - (section / 2) ** 2
            disc = b * b - 4 * c
            mdp.append((-b - math.sqrt(disc)) / 2 / math.sin(theta) if disc >= 0 else math.inf)
        counts = read_counts(np.array(mdp), 1.0, 0.0, 0.0, rng)
        measured = cal.distance(counts)
        estimate = locate_section(measured, theta)
        if not estimate.valid:
            print(f"| {to_mm(dmax):5.1f} | ({to_mm(cx):5.2f}, {to_mm(cy):5.2f}) | no estimate: {estimate.reason} | | |")
            continue
        l_sg = section_height(float(measured[0]), theta)
        oz = stem_offset_z(mm(10), estimate.diameter, l_sg, dmax)
        print(
            f"| {to_mm(dmax):5.1f} | ({to_mm(cx):5.2f}, {to_mm(cy):5.2f}) | ({to_mm(estimate.offset_x):5.2f}, "
            f"{to_mm(estimate.offset_y):5.2f}) | {to_mm(estimate.diameter):5.2f} (true {to_mm(section):5.2f}) "
            f"| {to_mm(oz):6.2f} |"
        )
    print("\n## Pick episodes (oracle: privileged scripted reference; random: uniform actions)\n")
    args.episodes = args.episodes_per_env
    return _episodes(args)


def _make_policy(name: str, env):
    """A policy for ``berry episodes``/``record``, from ``agents.registry`` (the random one is
    seeded once, through the env's action space, by the caller)."""
    from agents.registry import make_policy

    return make_policy(name, env)


def _episodes(args: argparse.Namespace) -> int:
    """Run a few episodes of each Pick env with the oracle and a random policy."""
    import gymnasium as gym

    import berry_env

    print("| env | policy | episodes | success | mean sim time [s] |")
    print("|---|---|---:|---:|---:|")
    for env_id in berry_env.PICK_ENV_IDS:
        for name in ("oracle", "random"):
            env = gym.make(env_id)
            env.action_space.seed(args.seed)
            policy = _make_policy(name, env)
            wins, times = 0, []
            for k in range(args.episodes):
                obs, _ = env.reset(seed=args.seed + k)
                while True:
                    action, _ = policy.predict(obs)
                    obs, _, term, trunc, info = env.step(action)
                    if term or trunc:
                        break
                wins += bool(info["is_success"])
                times.append(info["sim_time_s"])
            env.close()
            print(f"| {env_id} | {name} | {args.episodes} | {wins / args.episodes:.0%} | {np.mean(times):.2f} |")
    return 0


def _record(args: argparse.Namespace) -> int:
    """Save one episode as a GIF or MP4."""
    import gymnasium as gym

    import berry_env  # noqa: F401

    try:
        import imageio.v2 as imageio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise SystemExit("berry record needs imageio: pip install 'berry_env[render]'") from exc
    if not args.out.lower().endswith((".gif", ".mp4")):
        raise SystemExit(f"--out must end in .gif or .mp4, got {args.out!r}")
    from agents.registry import policy_env_kwargs

    env = gym.make(args.env, render_mode="rgb_array", **policy_env_kwargs(args.policy))
    env.action_space.seed(args.seed)
    policy = _make_policy(args.policy, env)
    obs, _ = env.reset(seed=args.seed)
    frames = [env.render()]
    for _ in range(args.max_steps):
        action, _ = policy.predict(obs)
        obs, _, term, trunc, info = env.step(action)
        frames.append(env.render())
        if term or trunc:
            break
    fps = env.unwrapped.metadata["render_fps"]
    env.close()
    if args.out.lower().endswith(".mp4"):
        try:
            imageio.mimsave(args.out, frames, fps=fps)
        except Exception as exc:  # imageio raises several types when no ffmpeg backend is installed
            raise SystemExit(f"writing MP4 needs an ffmpeg backend (pip install imageio-ffmpeg): {exc}") from exc
    else:
        imageio.mimsave(args.out, frames, duration=1000.0 / fps, loop=0)
    print(f"wrote {len(frames)} frames to {args.out} (success: {info['is_success']})")
    return 0


def _eval(args: argparse.Namespace) -> int:
    """Evaluate a policy over seeded episodes and print/write its metrics."""
    import json

    from agents.evaluation import evaluate, format_paired, markdown_table, paired_comparison, write_json

    env_kwargs = json.loads(args.env_kwargs) if args.env_kwargs else {}
    options = json.loads(args.policy_options) if args.policy_options else {}
    reference = None
    if args.paired_with:  # read it first: a wrong file fails before the episodes run
        with open(args.paired_with, encoding="utf-8") as fh:
            reference = json.load(fh)
        if reference.get("env_id") != args.env or "episodes_detail" not in reference:
            raise SystemExit(f"berry eval: --paired-with {args.paired_with} must be a berry eval --json file of "
                             f"{args.env}, got env {reference.get('env_id')!r}")
    result = evaluate(args.policy, args.env, args.episodes, args.seed, args.workers, env_kwargs, progress=True,
                      ray=args.ray, policy_options=options)
    print(markdown_table([result]))
    if reference is not None:
        try:
            paired = paired_comparison(result["episodes_detail"], reference["episodes_detail"])
        except ValueError as exc:
            raise SystemExit(f"berry eval: --paired-with {args.paired_with}: {exc}") from None
        result["paired_with"] = {"file": args.paired_with, "policy": reference.get("policy"), **paired}
        print(f"damage-free, paired with {reference.get('policy')} ({args.paired_with}): {format_paired(paired)}")
    if args.json:
        write_json(result, args.json)
        print(f"wrote {args.json}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from agents.bench import main as bench_main

    argv = ["--episodes", str(args.episodes), "--seed", str(args.seed), "--workers", str(args.workers),
            "--out", args.out]
    for p in args.policy or []:
        argv += ["--policy", p]
    if args.no_oracle:
        argv.append("--no-oracle")
    if args.check:
        argv += ["--check", args.check]
    if args.ray is not None:
        argv += ["--ray", args.ray]
    return bench_main(argv)


def _train(args: argparse.Namespace) -> int:
    from agents.train import main as train_main

    argv = ["--config", args.config]
    if args.resume:
        argv += ["--resume", args.resume]
    if args.total_timesteps is not None:
        argv += ["--total-timesteps", str(args.total_timesteps)]
    if args.out:
        argv += ["--out", args.out]
    if args.no_progress:
        argv += ["--no-progress"]
    return train_main(argv)


def _distill(args: argparse.Namespace) -> int:
    from agents.distill import main as distill_main

    argv = ["--config", args.config]
    for flag, value in (("--resume", args.resume), ("--rounds", args.rounds), ("--out", args.out)):
        if value is not None:
            argv += [flag, str(value)]
    if args.no_progress:
        argv += ["--no-progress"]
    return distill_main(argv)


def _paper(args: argparse.Namespace) -> int:
    """Reproduce the paper's experiments and write the report."""
    from pathlib import Path

    from berry_cli.paper import run

    run(args.out, args.episodes, args.seed, args.workers)
    print((Path(args.out) / "report.md").read_text())
    return 0


RAY_HELP = ("run the episodes as Ray tasks on the cluster at ADDRESS (host:port; 'auto', the default: join this machine's Ray instance or start one; 'local': a new local one) instead of --workers processes: the same records (needs the ray extra)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="berry", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the gripper's models end to end on built-in defaults")
    demo.add_argument("--seed", type=int, default=0, help="seed of the demo's random generator (default 0)")
    demo.add_argument("--berries", type=int, default=6, help="berries to localise (default 6)")
    demo.add_argument("--episodes-per-env", type=int, default=10, help="episodes per env and policy (default 10)")
    demo.set_defaults(func=_demo)
    episodes = sub.add_parser("episodes", help="run Pick episodes with the oracle and a random policy")
    episodes.add_argument("--episodes", type=int, default=10)
    episodes.add_argument("--seed", type=int, default=0)
    episodes.set_defaults(func=_episodes)
    rec = sub.add_parser("record", help="save one episode as a GIF or MP4")
    rec.add_argument("--env", default="berry_env/PickDense-v0")
    rec.add_argument("--policy", default="oracle",
                     help="oracle (privileged scripted reference), baseline, random, or an SB3 zip")
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--max-steps", type=int, default=300)
    rec.add_argument("--out", default="episode.gif")
    rec.set_defaults(func=_record)
    ev = sub.add_parser("eval", help="evaluate a policy (baseline, random, oracle or an SB3 zip) over seeded episodes")
    ev.add_argument("--policy", required=True,
                    help="baseline | baseline-camera | random | oracle | PATH to an SB3 model zip | an RLlib checkpoint "
                         "folder | module:factory")
    ev.add_argument("--env", default="berry_env/PickDense-v0")
    ev.add_argument("--episodes", type=int, default=50)
    ev.add_argument("--seed", type=int, default=0, help="episode k runs with seed SEED + k")
    ev.add_argument("--workers", type=int, default=1, help="worker processes (same results as 1)")
    ev.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS", help=RAY_HELP)
    ev.add_argument("--json", default=None, help="write the metrics (and every episode) to this JSON file")
    ev.add_argument("--env-kwargs", default=None, help='JSON dict of gym.make kwargs, e.g. \'{"neighbours": [8, 9]}\'')
    ev.add_argument("--policy-options", default=None,
                    help='JSON dict of the policy\'s options, e.g. \'{"sample": true}\' for an RLlib checkpoint')
    ev.add_argument("--paired-with", default=None, metavar="JSON",
                    help="another berry eval --json file of the same env and seeds: print (and write) the "
                         "exact paired comparison of the two runs' damage-free picks")
    ev.set_defaults(func=_eval)
    from agents.bench import BENCH_SEED

    be = sub.add_parser("bench", help="the main job: baseline vs shipped policies on the Pick envs (held-out seeds)")
    be.add_argument("--episodes", type=int, default=50)
    be.add_argument("--seed", type=int, default=BENCH_SEED)
    be.add_argument("--workers", type=int, default=2)
    be.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS", help=RAY_HELP)
    be.add_argument("--out", default="results/bench")
    be.add_argument("--policy", action="append", default=None, help="SB3 zip(s) to bench instead of the shipped ones")
    be.add_argument("--no-oracle", action="store_true", help="leave out the privileged oracle's reference rows")
    be.add_argument("--check", metavar="BENCH_JSON", default=None,
                    help="run the bench that wrote BENCH_JSON again and report every difference (exit 1 if any)")
    be.set_defaults(func=_bench)
    tr = sub.add_parser("train", help="train an SB3 policy from a YAML config (configs/train/*.yaml)")
    tr.add_argument("--config", required=True)
    tr.add_argument("--resume", default=None)
    tr.add_argument("--total-timesteps", type=int, default=None)
    tr.add_argument("--out", default=None)
    tr.add_argument("--no-progress", action="store_true")
    tr.set_defaults(func=_train)
    di = sub.add_parser("distill", help="distil a privileged teacher into a student by DAgger (configs/distill/*.yaml)")
    di.add_argument("--config", required=True)
    di.add_argument("--resume", default=None, metavar="RUN_DIR")
    di.add_argument("--rounds", type=int, default=None)
    di.add_argument("--out", default=None)
    di.add_argument("--no-progress", action="store_true")
    di.set_defaults(func=_distill)
    pap = sub.add_parser("paper", help="reproduce the paper's experiments: report.md, PNG figures, paper.json")
    pap.add_argument("--out", default="results/paper")
    pap.add_argument("--episodes", type=int, default=50, help="episodes per statistical experiment")
    pap.add_argument("--seed", type=int, default=0)
    pap.add_argument("--workers", type=int, default=2)
    pap.set_defaults(func=_paper)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
