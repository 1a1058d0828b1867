"""The ``berry`` command line.

``berry demo`` runs the gripper's models end to end on built-in defaults: the
kinematics (Eq. 1-4), the IR chain with and without the sunlight filter
(Fig. 5), section localisation (Eq. 5-9) of berries placed off-centre, and the
stem-length correction (Eq. 11-13); then a few episodes of every Pick env.
``berry episodes`` runs only the episodes, ``berry record`` saves one as a GIF
or MP4.  Subcommands that need torch, stable-baselines3, SciPy or Minari import them only
when they run, so ``berry --help``, ``berry demo`` and ``berry episodes`` need only the core
install.  The flags of ``bench``, ``robustness``, ``collect``, ``datasets``, ``export``, ``train``, ``distill`` and
``offline`` are declared by their modules
(``add_arguments``) and run by them (``run_command``).  Policies are named as ``agents.inference.registry`` names them.
"""

from __future__ import annotations

import argparse
import sys

from agents.arguments import json_object, positive_int


def _demo(args: argparse.Namespace) -> int:
    """The device's models end to end (``berry_env.demo``), then a few episodes of every Pick env."""
    from berry_env.demo import device_report

    print(device_report(args.seed, args.berries))
    print("\n## Pick episodes (oracle: privileged scripted reference; random: uniform actions)\n")
    args.episodes = args.episodes_per_env
    return _episodes(args)


def _episodes(args: argparse.Namespace) -> int:
    """A few episodes of each Pick env with the oracle and a random policy."""
    import berry_env
    from agents.evaluation.report import episodes_table

    print(episodes_table(berry_env.PICK_ENV_IDS, ("oracle", "random"), args.episodes, args.seed))
    return 0


def _record(args: argparse.Namespace) -> int:
    """Save one episode as a GIF or MP4."""
    import gymnasium as gym

    import berry_env  # noqa: F401
    from agents.inference.registry import build_policy, resolve_policy

    if not args.out.lower().endswith((".gif", ".mp4")):
        raise ValueError(f"--out must end in .gif or .mp4, got {args.out!r}")
    try:
        import imageio.v2 as imageio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("berry record needs imageio: pip install 'berry_env[render]'") from exc
    spec = resolve_policy(args.policy)
    env = gym.make(args.env, render_mode="rgb_array", **spec.env_kwargs)
    env.action_space.seed(args.seed)
    policy = build_policy(spec, env)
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
            raise ValueError(f"writing MP4 needs an ffmpeg backend (pip install imageio-ffmpeg): {exc}") from exc
    else:
        imageio.mimsave(args.out, frames, duration=1000.0 / fps, loop=0)
    print(f"wrote {len(frames)} frames to {args.out} (success: {info['is_success']})")
    return 0


def _eval(args: argparse.Namespace) -> int:
    """Evaluate a policy over seeded episodes and print/write its metrics."""
    import json

    from agents.evaluation import evaluate, format_paired, markdown_table, paired_comparison, write_json

    _check_env_id(args.env)
    reference = None
    if args.paired_with:  # read it first: a wrong file fails before the episodes run
        try:
            with open(args.paired_with, encoding="utf-8") as fh:
                reference = json.load(fh)
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"--paired-with {args.paired_with!r}: not a readable berry eval --json file ({exc})") from None
        if not isinstance(reference, dict) or reference.get("env_id") != args.env or "episodes_detail" not in reference:
            env = reference.get("env_id") if isinstance(reference, dict) else None
            raise ValueError(f"--paired-with {args.paired_with!r} must be a berry eval --json file of {args.env}, "
                             f"got env {env!r}")
    result = evaluate(args.policy, args.env, args.episodes, args.seed, args.workers, args.env_kwargs, progress=True,
                      ray=args.ray, policy_options=args.policy_options)
    print(markdown_table([result]))
    if reference is not None:
        try:
            paired = paired_comparison(result["episodes_detail"], reference["episodes_detail"])
            shippable = (paired_comparison(result["episodes_detail"], reference["episodes_detail"], "shippable_success")
                         if all("shippable_success" in r for r in reference["episodes_detail"]) else None)
        except ValueError as exc:
            raise ValueError(f"--paired-with {args.paired_with!r}: {exc}") from None
        result["paired_with"] = {"file": args.paired_with, "policy": reference.get("policy"), **paired,
                                 "shippable": shippable}
        print(f"damage-free, paired with {reference.get('policy')} ({args.paired_with}): {format_paired(paired)}")
        if shippable is not None:
            print(f"shippable, paired with {reference.get('policy')} ({args.paired_with}): {format_paired(shippable)}")
    if args.json:
        write_json(result, args.json)
        print(f"wrote {args.json}")
    return 0


def _check_env_id(env_id: str) -> None:
    """Gymnasium's own error (``gymnasium.error.Error``, naming the id and what is registered) for
    an id that is not registered, before anything runs."""
    import gymnasium as gym

    import berry_env  # noqa: F401  (registers the ids)

    gym.spec(env_id)


def _paper(args: argparse.Namespace) -> int:
    """Reproduce the paper's experiments and write the report."""
    from pathlib import Path

    from berry_cli.paper import run

    run(args.out, args.episodes, args.seed, args.workers)
    print((Path(args.out) / "report.md").read_text())
    return 0


USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, TypeError, KeyError, OSError, ImportError)
"""What a subcommand raises for input it cannot use (a value, a file, an id, a missing extra); with
Gymnasium's, zipfile's and PyYAML's own errors, :func:`main` says each in one line with exit
status 2.  ``--debug`` or ``BERRY_DEBUG=1`` shows the traceback instead."""

DEBUG_ENV = "BERRY_DEBUG"
"""The environment variable that, set to anything but empty or ``0``, shows tracebacks."""


def build_parser() -> argparse.ArgumentParser:
    from agents.datasets import collect, export_robomimic, reading
    from agents.evaluation import bench, robustness
    from agents.evaluation.ray_tasks import add_ray_argument
    from agents.training import distill, offline, train

    parser = argparse.ArgumentParser(prog="berry", description=__doc__.split("\n\n")[0])
    parser.add_argument("--debug", action="store_true",
                        help=f"show the Python traceback of an error (also: {DEBUG_ENV}=1)")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the gripper's models end to end on built-in defaults")
    demo.add_argument("--seed", type=int, default=0, help="seed of the demo's random generator (default 0)")
    demo.add_argument("--berries", type=positive_int, default=6, help="berries to localise (default 6)")
    demo.add_argument("--episodes-per-env", type=positive_int, default=10, help="episodes per env and policy (default 10)")
    demo.set_defaults(func=_demo)
    episodes = sub.add_parser("episodes", help="run Pick episodes with the oracle and a random policy")
    episodes.add_argument("--episodes", type=positive_int, default=10)
    episodes.add_argument("--seed", type=int, default=0)
    episodes.set_defaults(func=_episodes)
    rec = sub.add_parser("record", help="save one episode as a GIF or MP4")
    rec.add_argument("--env", default="berry_env/PickDense-v0")
    rec.add_argument("--policy", default="oracle",
                     help="oracle (privileged scripted reference), baseline, random, or an SB3 zip")
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--max-steps", type=positive_int, default=300)
    rec.add_argument("--out", default="episode.gif")
    rec.set_defaults(func=_record)
    ev = sub.add_parser("eval", help="evaluate a policy (baseline, random, oracle or an SB3 zip) over seeded episodes")
    ev.add_argument("--policy", required=True,
                    help="baseline | baseline-camera | random | oracle | PATH to an SB3 model zip | an RLlib checkpoint "
                         "folder | module:factory")
    ev.add_argument("--env", default="berry_env/PickDense-v0")
    ev.add_argument("--episodes", type=positive_int, default=50)
    ev.add_argument("--seed", type=int, default=0, help="episode k runs with seed SEED + k")
    ev.add_argument("--workers", type=positive_int, default=1, help="worker processes (same results as 1)")
    add_ray_argument(ev)
    ev.add_argument("--json", default=None, help="write the metrics (and every episode) to this JSON file")
    ev.add_argument("--env-kwargs", type=json_object, default=None,
                    help='JSON dict of gym.make kwargs, e.g. \'{"neighbours": [8, 9]}\'')
    ev.add_argument("--policy-options", type=json_object, default=None,
                    help='JSON dict of the policy\'s options, e.g. \'{"sample": true}\' for an RLlib checkpoint')
    ev.add_argument("--paired-with", default=None, metavar="JSON",
                    help="another berry eval --json file of the same env and seeds: print (and write) the "
                         "exact paired comparison of the two runs' damage-free picks and shippable picks")
    ev.set_defaults(func=_eval)
    be = sub.add_parser("bench", help="the main job: baseline vs shipped policies on the Pick envs (held-out seeds)")
    bench.add_arguments(be).set_defaults(func=bench.run_command)
    rob = sub.add_parser("robustness", help="policies along the perturbation suite's named axes, paired with nominal")
    robustness.add_arguments(rob).set_defaults(func=robustness.run_command)
    co = sub.add_parser("collect", help="record a policy's seeded episodes as a Minari dataset (the datasets extra)")
    collect.add_arguments(co).set_defaults(func=collect.run_command)
    ds = sub.add_parser("datasets", help="what recorded datasets hold: episodes, steps, seeds, outcome counts")
    reading.add_arguments(ds).set_defaults(func=reading.run_command)
    ex = sub.add_parser("export", help="write a recorded dataset in robomimic's HDF5 layout")
    export_robomimic.add_arguments(ex).set_defaults(func=export_robomimic.run_command)
    tr = sub.add_parser("train", help="train an SB3 policy from a YAML config (configs/train/*.yaml)")
    train.add_arguments(tr).set_defaults(func=train.run_command)
    di = sub.add_parser("distill", help="distil a privileged teacher into a student by DAgger (configs/distill/*.yaml)")
    distill.add_arguments(di).set_defaults(func=distill.run_command)
    of = sub.add_parser("offline", help="offline RL (d3rlpy's IQL) on recorded datasets (configs/offline/*.yaml)")
    offline.add_arguments(of).set_defaults(func=offline.run_command)
    pap = sub.add_parser("paper", help="reproduce the paper's experiments: report.md, PNG figures, paper.json")
    pap.add_argument("--out", default="results/paper")
    pap.add_argument("--episodes", type=positive_int, default=50, help="episodes per statistical experiment")
    pap.add_argument("--seed", type=int, default=0)
    pap.add_argument("--workers", type=positive_int, default=2)
    pap.set_defaults(func=_paper)
    return parser


def _user_errors() -> tuple[type[BaseException], ...]:
    """:data:`USER_ERRORS` with Gymnasium's (an unknown env id or version), zipfile's (a broken model
    zip) and PyYAML's (a config that is not YAML)."""
    import zipfile

    import gymnasium as gym
    import yaml

    return (*USER_ERRORS, gym.error.Error, zipfile.BadZipFile, yaml.YAMLError)


def _one_line(exc: BaseException) -> str:
    """``exc``'s message on one line (its type's name where it has none)."""
    text = " ".join(str(exc).split())
    if isinstance(exc, KeyError) and text.startswith("'") and text.endswith("'"):
        text = f"no key {text}"
    return text or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """``berry``: parse ``argv``, run the subcommand, and return its exit status; a user error is one
    line on stderr, ``berry <command>: error: <message>``, and status 2, as argparse's own."""
    import os

    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    try:
        return int(args.func(args))
    except _user_errors() as exc:
        if debug:
            raise
        print(f"berry {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
