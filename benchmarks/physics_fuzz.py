"""The physics fuzz scenarios of ``tests/test_physics_fuzz.py`` over more seeds, with the worst values.

    python benchmarks/physics_fuzz.py [--seeds 16] [--scenario SUBSTRING ...] [--json out.json]

Runs every scenario (or those whose name contains one of the ``--scenario`` substrings) over seeds
0 .. N-1, one seed at a time (an invariant broken in one seed does not hide the others), and prints,
per scenario, the worst value of every bound next to the bound and its share of it (values above
``REPORT_SHARE`` of their bound marked), the invariants broken and the wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

import test_physics_fuzz as fuzz  # noqa: E402

REPORT_SHARE = fuzz.MARGIN_SHARE
"""[-] a worst value above this share of its bound is marked in the table (the test's margin)."""


def run(names, seeds) -> dict:
    out = {}
    for name in names:
        t = time.perf_counter()
        worst = {key: (0.0, None) for key in fuzz.BOUNDS}
        broken, torn, cut = [], 0, 0
        for seed in seeds:
            try:
                r = fuzz.SCENARIOS[name]((seed,))
            except AssertionError as exc:
                broken.append(f"seed {seed}: {str(exc).splitlines()[0][:300]}")
                continue
            torn += r.torn
            cut += r.cut
            for key in fuzz.BOUNDS:
                value = getattr(r, key)
                if value > worst[key][0]:
                    worst[key] = (value, r.where.get(key))
        out[name] = {"worst": {k: v for k, (v, _) in worst.items()}, "where": {k: w for k, (_, w) in worst.items()},
                     "broken": broken, "torn": torn, "cut": cut, "wall_s": time.perf_counter() - t}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16, help="seeds 0 .. N-1 of every scenario (default 16)")
    ap.add_argument("--scenario", nargs="*", default=None, help="run only scenarios whose name contains one of these")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args(argv)
    names = [n for n in fuzz.SCENARIOS if not args.scenario or any(s in n for s in args.scenario)]
    seeds = range(args.seeds)
    t_all = time.perf_counter()
    res = run(names, seeds)
    units = {key: (scale, unit) for key, (_, scale, unit) in fuzz.BOUNDS.items()}
    print(f"seeds 0-{args.seeds - 1}; marked: over {REPORT_SHARE:.0%} of the bound")
    print(f"| scenario | {' | '.join(f'{k} [{units[k][1]}]' for k in fuzz.BOUNDS)} | torn | broken | wall [s] |")
    print(f"|---|{'---:|' * len(fuzz.BOUNDS)}---:|---|---:|")
    print(f"| bound | {' | '.join(f'{fuzz.BOUNDS[k][0] * units[k][0]:.2f}' for k in fuzz.BOUNDS)} | | | |")
    over = 0
    for name, r in res.items():
        cells = []
        for key, (bound, scale, _) in fuzz.BOUNDS.items():
            share = r["worst"][key] / bound
            over += share > REPORT_SHARE
            cells.append(f"{r['worst'][key] * scale:.2f} ({share:.0%}){' **over**' if share > REPORT_SHARE else ''}")
        print(f"| {name} | {' | '.join(cells)} | {r['torn']} | {len(r['broken'])} | {r['wall_s']:.1f} |")
    for name, r in res.items():
        for key, where in r["where"].items():
            if where and r["worst"][key] / fuzz.BOUNDS[key][0] > 0.5:
                print(f"  {name}: worst {key} {r['worst'][key] * units[key][0]:.3f} {units[key][1]} at {where}")
        for b in r["broken"]:
            print(f"  {name}: invariant broken, {b}")
    print(f"total {time.perf_counter() - t_all:.1f} s; values over {REPORT_SHARE:.0%} of their bound: {over}; "
          f"invariants broken: {sum(len(r['broken']) for r in res.values())}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seeds": args.seeds, "report_share": REPORT_SHARE, "results": res}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
