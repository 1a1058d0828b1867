"""The paper's experiments reproduced in the simulation (``berry paper``).

Each experiment below runs the simulation as it is; nothing is tuned to hit the
paper's number.  What was chosen with a paper number in view is said: the PID
gain (``configs/baseline.yaml``: kp = 1.5 /s makes a first-order loop settle
from 6.34 mm to 1.5 mm in about 1 s, the paper's Fig. 9 figure); everything
else is a prediction.

Writes ``report.md`` (figures as PNG beside it) and ``paper.json`` into the
output folder.  ``episodes`` scales every statistical experiment.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

import berry_env  # noqa: F401
from baselines.paper_controller import ControllerConfig, PaperController, Phase
from berry_env.observation import STATE
from berry_env.gripper import DEFAULT_GEOMETRY as G
from berry_env.gripper import cutter_angle, opening_radius, servo_angle_for_opening
from berry_env.perception import DEFAULT_IR_SPEC, AmbientLight, IRCalibration, read_counts
from berry_env.units import deg, mm, to_deg, to_mm

PAPER = {
    "diameter_error_mm": {"mean": 0.81, "std": 0.93},
    "pid_settle_s": {"1.5mm": 1.0, "0.1mm": 3.0},
    "stem_length_mm": {"mean": 10.13, "std": 2.64},
    "isolated_success_at_origin": 0.9677,
    "field_success": {"with_damage": 0.5893, "without_damage": 0.5357},
    "time_per_berry_s": {"picking": 7.49, "total": 10.62},
}


def fig4_kinematics() -> dict:
    phi_open = np.linspace(0.0, G.max_servo_angle, 60)
    phi_cut = np.linspace(G.min_servo_angle, 0.0, 30)
    r = np.asarray(opening_radius(phi_open))
    chord = G.max_opening_radius * phi_open / G.max_servo_angle
    return {
        "phi_deg": to_deg(phi_open).tolist(),
        "r_mm": to_mm(r).tolist(),
        "phi_cutter_deg": to_deg(phi_cut).tolist(),
        "beta_deg": to_deg(np.asarray(cutter_angle(phi_cut))).tolist(),
        "r_at_28.3deg_mm": float(to_mm(opening_radius(deg(28.3)))),
        "max_deviation_from_linear_mm": float(to_mm(np.max(np.abs(r - chord)))),
    }


def fig5_ir(seed: int) -> dict:
    """A berry at 12 mm for 20 s under changing sunlight, filtered and not; and the calibration."""
    rng = np.random.default_rng(seed)
    spec = DEFAULT_IR_SPEC
    cal = IRCalibration.measure(np.random.default_rng(seed + 1), spec)
    out = {}
    for led_filter in (True, False):
        sun = AmbientLight(mean_level=0.4, level_std=0.25, time_constant=1.5)
        sun.reset(rng)
        t, readings, level = [], [], []
        for k in range(int(20.0 / spec.sample_period)):
            on = sun.advance(spec.sample_period - spec.led_period, rng)
            off = sun.advance(spec.led_period, rng)
            readings.append(float(read_counts(mm(12), 1.0, on, off, rng, led_filter, spec)))
            level.append(sun.level)
            t.append(k * spec.sample_period)
        d = cal.distance(np.array(readings))
        key = "filtered" if led_filter else "unfiltered"
        out[key] = {
            "t_s": t, "reading": readings, "sun_level": level,
            "reading_std": float(np.std(readings)),
            "distance_error_mm": {"mean": float(to_mm(np.mean(d[np.isfinite(d)] - mm(12)))),
                                  "std": float(to_mm(np.std(d[np.isfinite(d)])))},
        }
    out["calibration"] = {"distance_mm": to_mm(np.array(cal.distances)).tolist(), "reading": list(cal.readings)}
    return out


def fig7_diameter(episodes: int, seed: int) -> dict:
    """Berries moved up and down through the open gripper; the largest IR section is the
    measured shoulder diameter (paper Fig. 7)."""
    env = gym.make("berry_env/PickIsolated-v0")
    ctl = PaperController()
    errors = []
    try:
        for k in range(episodes):
            env.reset(seed=seed + k)
            w = env.unwrapped.world
            spec = w.berries[0].spec
            opening = min(spec.shoulder_diameter / 2 + mm(6), G.max_opening_radius)
            phi = float(servo_angle_for_opening(opening))
            calyx, _ = w.fruit_pose(0)
            shoulder_z = w.fruit_shoulder_centre(0)[2]
            best = 0.0
            # scan: joint plane from 45 mm below the shoulder up to 5 mm below it and back down
            for target_dz in np.concatenate([np.linspace(-0.045, -0.005, 40), np.linspace(-0.005, -0.045, 40)]):
                for _ in range(3):
                    pos = w.mount_position()
                    goal = np.array([calyx[0], calyx[1], shoulder_z + target_dz])
                    w.command(np.clip((goal - pos) * 10.0, -0.05, 0.05), phi)
                    w.step(1)
                counts, _, _ = env.unwrapped.ir_sensors.sample(w, env.unwrapped.np_random)
                obs = np.zeros(STATE.size)
                obs[STATE["ir_counts"]] = counts / DEFAULT_IR_SPEC.adc_full_scale
                obs[STATE["servo_angle"]] = w.servo_angle / G.max_servo_angle
                est, _, _ = ctl.sense(obs)
                if est.valid:
                    best = max(best, est.diameter)
            if best > 0:
                errors.append(to_mm(best - spec.shoulder_diameter))
    finally:
        env.close()
    errors = np.array(errors)
    return {"episodes": int(errors.size), "mean": float(np.mean(np.abs(errors))), "std": float(np.std(errors)),
            "signed_mean": float(np.mean(errors)), "errors_mm": errors.tolist()}


def fig9_pid(seed: int) -> dict:
    """PID alignment from a 6.34 mm initial error (paper Fig. 9), error read by the IR sensors."""
    out = {}
    for threshold in (1.5, 0.1):
        env = gym.make("berry_env/PickIsolated-v0", berry_tilt_deg=[0, 0], detection_sigma_mm=0.0,
                       diameter_sigma_mm=0.0)
        cfg = ControllerConfig.load(threshold_mm=threshold, align_timeout_s=8.0, opening_margin_mm=10.0)
        ctl = PaperController(cfg)
        env.reset(seed=seed)
        w = env.unwrapped.world
        # the set-up: the berry hangs 6.34 mm off where the gripper is sent (a detection off by that much)
        env.unwrapped.detection.shoulder_centre[0] += mm(6.34)
        obs = env.unwrapped.observation()
        trace_t, trace_e, true_e = [], [], []
        t_align = None
        for _ in range(400):
            aligning = ctl.phase() == Phase.ALIGN
            if aligning:
                est, _, _ = ctl.sense(obs)
                if t_align is None:
                    t_align = w.sim_time
                if est.valid:
                    trace_t.append(w.sim_time - t_align)
                    trace_e.append(to_mm(math.hypot(est.offset_x, est.offset_y)))
                    rel = w.fruit_shoulder_centre(0) - w.mount_position()
                    true_e.append(to_mm(math.hypot(rel[0], rel[1])))
            elif t_align is not None:
                break
            action, _ = ctl.predict(obs)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        env.close()

        def settle(values):
            """First time after which the error stays under the threshold."""
            v = np.array(values)
            if not v.size or v[-1] >= threshold:
                return None
            above = np.flatnonzero(v >= threshold)
            return float(trace_t[above[-1] + 1]) if above.size else float(trace_t[0])

        e = np.array(trace_e)
        out[f"{threshold}mm"] = {"settle_s": settle(trace_e), "settle_true_s": settle(true_e), "t_s": trace_t,
                                 "ir_error_mm": trace_e, "true_error_mm": true_e,
                                 "initial_error_mm": float(e[0]) if e.size else None}
    return out


def run(out_dir: str | Path, episodes: int = 50, seed: int = 0, workers: int = 1) -> dict:
    from agents.evaluation import evaluate

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    res: dict = {"episodes": episodes, "seed": seed}
    res["fig4"] = fig4_kinematics()
    res["fig5"] = fig5_ir(seed)
    fig7 = fig7_diameter(max(2, episodes // 2), seed)
    res["diameter_error_mm"] = {"mean": fig7["mean"], "std": fig7["std"], "signed_mean": fig7["signed_mean"],
                                "berries": fig7["episodes"]}
    fig9 = fig9_pid(seed)
    res["pid_settle_s"] = {"1.5mm": fig9["1.5mm"]["settle_s"], "0.1mm": fig9["0.1mm"]["settle_s"]}
    res["pid_settle_true_s"] = {"1.5mm": fig9["1.5mm"]["settle_true_s"], "0.1mm": fig9["0.1mm"]["settle_true_s"]}
    iso = evaluate("baseline", "berry_env/PickIsolated-v0", episodes, seed, workers)
    res["stem_length_mm"] = iso["stem_length_mm"]
    by_offset = {}
    for off in (-6, -4, -2, 0, 2, 4, 6):
        if off == 0:
            r = iso
        else:
            r = evaluate("baseline", "berry_env/PickIsolated-v0", episodes, seed, workers,
                         controller_overrides={"target_x_mm": float(off)})
        by_offset[str(off)] = r["success_rate"]
    res["isolated_success_by_offset"] = by_offset
    dense = evaluate("baseline", "berry_env/PickDense-v0", episodes, seed, workers)
    res["field_success"] = {"with_damage": dense["success_rate"], "without_damage": dense["damage_free_success_rate"],
                            "with_damage_ci95": dense["success_ci95"]}
    harvest = evaluate("baseline", "berry_env/Harvest-v0", max(2, episodes // 5), seed, workers)
    picked = [r for r in harvest["episodes_detail"] if r["picked"]]
    res["time_per_berry_s"] = {
        "picking": float(np.mean([r["time_per_berry_s"] for r in picked])) if picked else None,
        "total": float(np.mean([r["total_time_per_berry_s"] for r in picked])) if picked else None,
        "rows": len(picked),
    }
    res["paper"] = PAPER
    (out_dir / "paper.json").write_text(json.dumps(res, indent=2))
    _figures(out_dir, res, fig7, fig9)
    _report(out_dir, res)
    return res


def _figures(out_dir: Path, res: dict, fig7: dict, fig9: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f4 = res["fig4"]
    fig, ax = plt.subplots(1, 2, figsize=(8, 3))
    ax[0].plot(f4["phi_deg"], f4["r_mm"], "r")
    ax[0].set(xlabel="servo angle phi [deg]", ylabel="opening radius r [mm]", title="Fig. 4 (sim): r(phi)")
    ax[1].plot(f4["phi_cutter_deg"], f4["beta_deg"], "b")
    ax[1].set(xlabel="servo angle phi [deg]", ylabel="blade angle beta [deg]", title="Fig. 4 (sim): beta(phi)")
    fig.tight_layout()
    fig.savefig(out_dir / "fig4_kinematics.png", dpi=90)
    plt.close(fig)

    f5 = res["fig5"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3))
    ax[0].plot(f5["unfiltered"]["t_s"], f5["unfiltered"]["reading"], label="LED filter off")
    ax[0].plot(f5["filtered"]["t_s"], f5["filtered"]["reading"], color="gray", label="LED filter on")
    ax[0].set(xlabel="t [s]", ylabel="reading [counts]", title="Fig. 5a (sim): berry at 12 mm, changing sun")
    ax[0].legend()
    ax[1].plot(f5["calibration"]["distance_mm"], f5["calibration"]["reading"], "o-")
    ax[1].set(xlabel="distance [mm]", ylabel="filtered reading [counts]", title="Fig. 5b (sim): calibration")
    fig.tight_layout()
    fig.savefig(out_dir / "fig5_ir.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(9, 3))
    ax[0].hist(fig7["errors_mm"], bins=15)
    ax[0].set(xlabel="measured - true shoulder diameter [mm]", ylabel="berries", title="Fig. 7 (sim)")
    for key, style in (("1.5mm", "b"), ("0.1mm", "g")):
        ax[1].plot(fig9[key]["t_s"], fig9[key]["ir_error_mm"], style, label=f"threshold {key} (IR)")
    ax[1].axhline(1.5, color="k", lw=0.5)
    ax[1].set(xlabel="t [s]", ylabel="|error| [mm]", title="Fig. 9 (sim): PID from 6.34 mm")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(out_dir / "fig7_fig9.png", dpi=90)
    plt.close(fig)


def _fmt(v, digits=2, pct=False):
    if v is None:
        return "not reached"
    return f"{v:.1%}" if pct else f"{v:.{digits}f}"


def _report(out_dir: Path, res: dict) -> None:
    p = PAPER
    d, pid, stem, fs, tb = (res["diameter_error_mm"], res["pid_settle_s"], res["stem_length_mm"],
                            res["field_success"], res["time_per_berry_s"])
    lines = [
        "# The paper's experiments in berry_env",
        "",
        f"Generated by `berry paper` ({res['episodes']} episodes per statistical experiment, seed {res['seed']}). "
        "The paper's figures are images that are not in its source: only the numbers in its text are known, and "
        "they stand beside the simulated ones. The PID gain was chosen so that a first-order loop settles from "
        "6.34 mm to 1.5 mm in about 1 s (the paper's Fig. 9 figure); everything else is a prediction.",
        "",
        "| experiment | paper | simulation |",
        "|---|---|---|",
        f"| Fig. 4: r(28.3 deg) | 40 mm | {res['fig4']['r_at_28.3deg_mm']:.2f} mm (max {res['fig4']['max_deviation_from_linear_mm']:.2f} mm off linear) |",
        f"| Fig. 5a: reading std under changing sun, filter on / off | stable / unstable | "
        f"{res['fig5']['filtered']['reading_std']:.1f} / {res['fig5']['unfiltered']['reading_std']:.1f} counts |",
        f"| Fig. 7: diameter error [mm] | {p['diameter_error_mm']['mean']} +/- {p['diameter_error_mm']['std']} | "
        f"{d['mean']:.2f} +/- {d['std']:.2f} (signed mean {d['signed_mean']:+.2f}, {d['berries']} berries) |",
        f"| Fig. 9: settling to 1.5 mm [s], IR-measured (true) error | ~{p['pid_settle_s']['1.5mm']} | "
        f"{_fmt(pid['1.5mm'])} ({_fmt(res['pid_settle_true_s']['1.5mm'])}) |",
        f"| Fig. 9: settling to 0.1 mm [s], IR-measured (true) error | ~{p['pid_settle_s']['0.1mm']} | "
        f"{_fmt(pid['0.1mm'])} ({_fmt(res['pid_settle_true_s']['0.1mm'])}) |",
        f"| Fig. 12: stem length for 10 mm [mm] | {p['stem_length_mm']['mean']} +/- {p['stem_length_mm']['std']} | "
        f"{_fmt(stem['mean'])} +/- {_fmt(stem['std'])} |",
        f"| Table II: isolated success at the gripper origin | {p['isolated_success_at_origin']:.2%} | "
        f"{res['isolated_success_by_offset']['0']:.1%} |",
        f"| Table III: dense clusters, success counting damaged | {p['field_success']['with_damage']:.2%} | {fs['with_damage']:.1%} |",
        f"| Table III: dense clusters, success without damage | {p['field_success']['without_damage']:.2%} | {fs['without_damage']:.1%} |",
        f"| Fig. 13: time per berry, picking only [s] | {p['time_per_berry_s']['picking']} | {_fmt(tb['picking'])} |",
        f"| Fig. 13: time per berry, all-inclusive [s] | {p['time_per_berry_s']['total']} | {_fmt(tb['total'])} |",
        "",
        "Table II (simulated) success against the cutting-position offset target_x (mm): "
        + ", ".join(f"{k}: {v:.0%}" for k, v in res["isolated_success_by_offset"].items()),
        "",
        "![Fig. 4](fig4_kinematics.png)",
        "![Fig. 5](fig5_ir.png)",
        "![Fig. 7 and 9](fig7_fig9.png)",
        "",
        "## Where the simulation and the paper differ, and why",
        "",
        "- Fig. 13, all-inclusive time: the simulation has no image processing and its punnet stands next to the "
        "row, so its 'total' lacks the paper's detection time and long placing trips; it is a lower bound.",
        "- Fig. 7: the simulated gripper overestimates the shoulder diameter by about 2 mm. The sensors sit 30 mm "
        "along the fingers, so at the shoulder the beams are ~20 mm long, where one ADC count is ~0.4 mm of "
        "distance; the maximum over a scan picks the largest overestimate, and three hits at slightly different "
        "heights on the bulge do not lie on one section. The same happens with the read noise set to zero (the "
        "quantisation alone), so it is not a noise setting to calibrate away; the paper's berries may have been "
        "scanned closer to the sensors.",
        "- Fig. 9, 0.1 mm: the simulated IR readings carry noise of a few tenths of a mm at the sensors' working "
        "distance, so the IR-measured error may never settle under 0.1 mm; the paper's berry was held still in "
        "the lab.",
        "- Table III: the paper's field failures include detection, reach and dynamic disturbances; the simulation's "
        "dense scenes model only the cluster (neighbours and leaves), the detection error and the gripper.",
        "- Fig. 12: the simulation's berries incline up to 15 deg to their stems (the paper's named cause of large "
        "errors); the spread follows from that choice of range.",
        "",
    ]
    (out_dir / "report.md").write_text("\n".join(lines))
