"""Env steps per second and reset time of every berry_env id, with panda-gym's
PandaPickAndPlace-v3 measured in the same run as the reference, and the
stability of the berries under random actions.

    python benchmarks/env_speed.py [--env ID ...] [--steps 3000] [--resets 50] [--rounds 3] [--json out.json]

PickDense-v0 (when measured) is measured in its default observation mode, with the camera
stream (``obs_mode="camera"``), which re-detects the target every second step, and with both
camera streams (``obs_mode="cameras"``: the container camera's too).

Every env gets the same kind of load: uniformly random actions from a seeded
action space, reset when an episode ends (resets counted in the step time, as
a training loop sees them).  A berry_env action whose cut command is above 0.5
(one in four uniform samples) runs the whole 1 s close-cut-drop sequence in
that step and ends the episode; so each berry env is measured twice, with
uniform random actions and with random motion but no cut (the steps a policy
spends searching and aligning, almost all of its steps).  Stability: the fastest hanging (not yet cut) berry
seen at any step, which must stay under ``MAX_HANGING_SPEED``.

The machine's speed drifts over a run (the same row measured 850-1300 steps/s within
minutes on the 2-core machine), so every row is measured ``--rounds`` times, the rows
taking turns, each round with its own seeds, and the table gives each row's median over
the rounds.  Panda is measured again right before each berry row in every round, and
"vs Panda" is the median of each row's ratios to the Panda run just before it, which
cancels the drift (the lowest and highest of those ratios are printed beside it); the
Panda row gives the median of all its runs.

Then where a PickDense-v0 motion step's CPU time goes (in the default mode and, when PickDense
is measured, with both cameras), and what a camera's sight line costs in the physics world with
the streams' filter mask and with one that no body matches (Bullet's simple broadphase runs a
ray's narrow phase against every body either way), and in the sight world the streams cast in.

Last, for Harvest-v0 and PickDense-v0 (when measured), Bullet's ``stepSimulation`` time per
step with berries and leaves at rest allowed to fall asleep (as the world sets them) and with all
of them kept awake: how cheap far berries are.
panda-gym is a benchmark-only dependency (``pip install panda-gym``); without it
the reference row is skipped and says so.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium as gym
import numpy as np

import berry_env

MAX_HANGING_SPEED = 1.0
"""[m/s] bound on any hanging berry's speed under random actions: the mount moves at
most 0.1 m/s and a finger tip at most ~2.5 m/s, so a faster berry means the solver
has injected energy."""


def measure(env_id: str, steps: int, resets: int, seed: int = 0, berry: bool = True, cut: bool = True,
            env_kwargs: dict | None = None) -> dict:
    env = gym.make(env_id, **(env_kwargs or {}))
    env.reset(seed=seed)
    env.action_space.seed(seed)
    t0 = time.perf_counter()
    for i in range(resets):
        env.reset(seed=seed + 1 + i)
    reset_ms = (time.perf_counter() - t0) / resets * 1e3
    env.reset(seed=seed)
    fastest = 0.0
    episodes = 0
    t0 = time.perf_counter()
    probe_time = 0.0
    for i in range(steps):
        action = env.action_space.sample()
        if not cut:
            action[4] = -1.0  # never run the cut sequence: only motion steps
        _, _, term, trunc, _ = env.step(action)
        if berry and i % 10 == 0:
            p0 = time.perf_counter()
            world = env.unwrapped.world
            speeds = world.fruit_speeds()
            hanging = np.array([b.attached for b in world.berries])
            if hanging.any():
                fastest = max(fastest, float(speeds[hanging].max()))
            probe_time += time.perf_counter() - p0
        if term or trunc:
            episodes += 1
            env.reset()
    elapsed = time.perf_counter() - t0 - probe_time
    env.close()
    label = env_id + "".join(f" {k}={v}" for k, v in (env_kwargs or {}).items())
    row = {"env_id": label, "actions": "random" if cut else "random, no cut", "steps_per_s": steps / elapsed,
           "reset_ms": reset_ms, "episodes": episodes}
    if berry:
        row["fastest_hanging_berry_m_s"] = fastest
    return row


def combine(runs: list[dict], panda_runs: list[dict]) -> dict:
    """One row from its rounds: the median steps/s and reset time, the median ratio to Panda's
    steps/s measured just before it, the episodes of all rounds, the fastest hanging berry of all rounds."""
    row = dict(runs[0])
    row["steps_per_s"] = float(np.median([r["steps_per_s"] for r in runs]))
    row["reset_ms"] = float(np.median([r["reset_ms"] for r in runs]))
    ratios = [r["steps_per_s"] / p["steps_per_s"] for r, p in zip(runs, panda_runs)]
    row["vs_panda"] = float(np.median(ratios))
    row["vs_panda_rounds"] = ratios
    row["steps_per_s_rounds"] = [r["steps_per_s"] for r in runs]
    row["episodes"] = sum(r["episodes"] for r in runs)
    if "fastest_hanging_berry_m_s" in row:
        row["fastest_hanging_berry_m_s"] = max(r["fastest_hanging_berry_m_s"] for r in runs)
    return row


def _motion_actions(env, steps: int) -> list:
    """``steps`` random actions from the env's seeded action space, the cut command off."""
    actions = [env.action_space.sample() for _ in range(steps)]
    for a in actions:
        a[4] = -1.0
    return actions


def _motion_steps(env, actions: list) -> None:
    """Step ``env`` through ``actions``, resetting when an episode ends."""
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()


def sleeping_saves(env_id: str, steps: int, seed: int = 0) -> dict:
    """[us per env step] Bullet's ``stepSimulation`` time under random motion without the cut,
    with berries and leaves allowed to sleep once at rest (as the world sets them) and with every
    one of them kept awake: what sleeping saves on bodies the gripper does not touch."""
    out = {"env_id": env_id}
    for label, allow in (("sleeping_us", True), ("awake_us", False)):
        env = gym.make(env_id)
        world = env.unwrapped.world
        world.allow_sleeping = allow
        env.reset(seed=seed)
        env.action_space.seed(seed)
        client, spent = world.client, [0.0]
        step_simulation = client.stepSimulation

        def timed(_f=step_simulation):
            t = time.perf_counter()
            _f()
            spent[0] += time.perf_counter() - t

        client.stepSimulation = timed
        _motion_steps(env, _motion_actions(env, steps))
        env.close()
        out[label] = spent[0] / steps * 1e6
    return out


def profile_step(env_id: str, steps: int, seed: int = 0, env_kwargs: dict | None = None) -> dict:
    """[us per env step] where a motion step's time goes (random motion, no cut): Bullet's
    ``stepSimulation``, the ray casts (IR beams, and the cameras' sight lines with a camera
    ``obs_mode``), the other PyBullet queries, and the Python rest.  CPU time of this process,
    measured by wrapping the env's Bullet clients (the physics world's and the sight world's)."""
    env = gym.make(env_id, **(env_kwargs or {}))
    env.reset(seed=seed)
    env.action_space.seed(seed)
    world = env.unwrapped.world
    if world.sight_client is None and env.unwrapped.camera_stream is not None:
        _motion_steps(env, _motion_actions(env, 2))  # a stream's first image builds the sight world
    spent = {"stepSimulation": 0.0, "rayTestBatch": 0.0, "other PyBullet calls": 0.0}
    for client in [c for c in (world.client, world.sight_client) if c is not None]:
        for name in [n for n in dir(client) if not n.startswith("_")]:
            f = getattr(client, name)
            if not callable(f) or name in ("disconnect",):
                continue
            key = name if name in spent else "other PyBullet calls"

            def timed(*a, _f=f, _key=key, **k):
                t = time.process_time()
                try:
                    return _f(*a, **k)
                finally:
                    spent[_key] += time.process_time() - t

            setattr(client, name, timed)
    actions = _motion_actions(env, steps)
    t0 = time.process_time()
    _motion_steps(env, actions)
    total = time.process_time() - t0
    env.close()
    row = {k: v / steps * 1e6 for k, v in spent.items()}
    row["Python (env, sensor model, reward)"] = (total - sum(spent.values())) / steps * 1e6
    row["total"] = total / steps * 1e6
    return row


NO_BODY_MASK = 1 << 30
"""A ray filter mask that no body's collision group matches (the world's groups are
``COLLIDE_DEFAULT``, ``COLLIDE_FRUIT``, ``COLLIDE_GROUND``, ``COLLIDE_LEAF``, Bullet's static 2, and 0)."""


def ray_costs(steps: int = 40, seed: int = 0, repeats: int = 200) -> dict:
    """[us per ray] the cameras' sight lines in a PickDense-v0 scene (``obs_mode="cameras"``,
    after ``steps`` random motion steps), cast ``repeats`` times in the physics world with the
    streams' filter mask (fruit, leaves, gripper) and with one that no body matches (what a body
    left out of a ray's mask saves in Bullet's simple broadphase), and in the sight world with
    the streams' mask (where the streams cast them).  CPU time."""
    from berry_env.sim.world import COLLIDE_DEFAULT, COLLIDE_FRUIT, COLLIDE_LEAF

    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    _motion_steps(env, _motion_actions(env, steps))
    u = env.unwrapped
    client = u.world.client
    row = {}
    for camera, stream in (("platform camera", u.camera_stream), ("container camera", u.container_stream)):
        cam, pts = stream.sight_points(u.world)
        froms, tos = [cam.tolist()] * len(pts), pts.tolist()
        streams_mask = COLLIDE_FRUIT | COLLIDE_LEAF | COLLIDE_DEFAULT
        for where, c, mask_name, mask in (("physics world", client, "streams' mask", streams_mask),
                                          ("physics world", client, "no body", NO_BODY_MASK),
                                          ("sight world", u.world.sight_client, "streams' mask", streams_mask)):
            t0 = time.process_time()
            for _ in range(repeats):
                c.rayTestBatch(froms, tos, collisionFilterMask=mask)
            row[f"{camera}, {where}, {mask_name}"] = (time.process_time() - t0) / (repeats * len(pts)) * 1e6
    env.close()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--resets", type=int, default=50)
    parser.add_argument("--rounds", type=int, default=3, help="times every row is measured, rows taking turns")
    parser.add_argument("--env", nargs="+", default=list(berry_env.ENV_IDS), help="berry_env ids (default: all)")
    parser.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = parser.parse_args()
    try:
        import panda_gym  # noqa: F401

        has_panda = True
    except ImportError:
        has_panda = False
        print("panda-gym not installed: no reference row (pip install panda-gym)")
    configs = [(env_id, {}, cut) for env_id in args.env for cut in (True, False)]
    if "berry_env/PickDense-v0" in args.env:
        configs += [("berry_env/PickDense-v0", {"obs_mode": mode}, cut) for mode in ("camera", "cameras")
                    for cut in (True, False)]
    runs = {k: [] for k in range(len(configs))}
    panda_runs, panda_for = [], {k: [] for k in range(len(configs))}
    for r in range(args.rounds):
        seed = 1000 * r  # each round its own episodes: a row's figure is not one seed's 10 episodes
        for k, (env_id, kwargs, cut) in enumerate(configs):
            if has_panda:  # Panda again right before each berry row: the two figures are of the same minute
                panda_runs.append(measure("PandaPickAndPlace-v3", args.steps, args.resets, seed=seed, berry=False))
            runs[k].append(measure(env_id, args.steps, args.resets, seed=seed, cut=cut, env_kwargs=kwargs))
            if has_panda:
                panda_for[k].append(panda_runs[-1])
    rows = []
    if has_panda:
        rows.append(combine(panda_runs, panda_runs))
        rows[0]["actions"] = "random"
    rows += [combine(runs[k], panda_for[k] or runs[k]) for k in range(len(configs))]
    print(f"\n{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"{args.steps} random-action steps per env and round, median of {args.rounds} rounds\n")
    print("| env | actions | steps/s | vs Panda | vs Panda, lowest-highest round | episodes | reset [ms] | fastest hanging berry [m/s] |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        rel = f"{r['vs_panda']:.2f}x" if has_panda else "-"
        spread = (f"{min(r['vs_panda_rounds']):.2f}-{max(r['vs_panda_rounds']):.2f}x"
                  if has_panda and not r["env_id"].startswith("Panda") else "-")
        fast = f"{r['fastest_hanging_berry_m_s']:.3f}" if "fastest_hanging_berry_m_s" in r else "-"
        print(f"| {r['env_id']} | {r['actions']} | {r['steps_per_s']:.0f} | {rel} | {spread} | {r['episodes']} "
              f"| {r['reset_ms']:.2f} | {fast} |")
    prof = profile_step("berry_env/PickDense-v0", min(args.steps, 2000))
    print("\nberry_env/PickDense-v0, one motion step (random, no cut), CPU time:\n")
    print("| part | us per step | share |")
    print("|---|---:|---:|")
    for k, v in prof.items():
        print(f"| {k} | {v:.0f} | {v / prof['total'] * 100:.0f} % |")
    prof_cameras, rays = None, None
    if "berry_env/PickDense-v0" in args.env:
        prof_cameras = profile_step("berry_env/PickDense-v0", min(args.steps, 2000), env_kwargs={"obs_mode": "cameras"})
        print("\nberry_env/PickDense-v0 obs_mode=cameras, one motion step (random, no cut), CPU time:\n")
        print("| part | us per step | share |")
        print("|---|---:|---:|")
        for k, v in prof_cameras.items():
            print(f"| {k} | {v:.0f} | {v / prof_cameras['total'] * 100:.0f} % |")
        rays = ray_costs()
        print("\nA camera's sight line in a PickDense-v0 scene, CPU time per ray, by the ray's filter mask:\n")
        print("| sight lines, where cast, mask | us per ray |")
        print("|---|---:|")
        for k, v in rays.items():
            print(f"| {k} | {v:.1f} |")
    sleep_rows = [sleeping_saves(env_id, min(args.steps, 3000)) for env_id in ("berry_env/Harvest-v0", "berry_env/PickDense-v0")
                  if env_id in args.env]
    if sleep_rows:
        print("\nBullet's stepSimulation per env step (random motion, no cut), bodies at rest sleeping or all kept awake:\n")
        print("| env | sleeping [us] | all awake [us] |")
        print("|---|---:|---:|")
        for r in sleep_rows:
            print(f"| {r['env_id']} | {r['sleeping_us']:.0f} | {r['awake_us']:.0f} |")
    unstable = [r["env_id"] for r in rows if r.get("fastest_hanging_berry_m_s", 0.0) > MAX_HANGING_SPEED]
    print(f"\nberry stability (every hanging berry under {MAX_HANGING_SPEED} m/s): "
          f"{'FAILED for ' + ', '.join(unstable) if unstable else 'ok'}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows, "profile_us_per_step": prof, "profile_cameras_us_per_step": prof_cameras,
                       "ray_cost_us": rays, "sleeping": sleep_rows}, fh, indent=2)


if __name__ == "__main__":
    main()
