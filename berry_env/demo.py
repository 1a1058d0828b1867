"""What ``berry demo`` shows of the device's models, on built-in defaults: the kinematics (Eq. 1-4),
the IR chain with and without the sunlight filter (Fig. 5), section localisation (Eq. 5-9) of
berries placed off-centre through the full sensor chain, and the stem-length correction
(Eq. 11-13), as Markdown."""

from __future__ import annotations

import math

import numpy as np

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


def device_report(seed: int = 0, berries: int = 6) -> str:
    """The device models' demo as Markdown: ``berries`` berries localised, every random draw from
    a generator seeded with ``seed``."""
    lines: list[str] = []

    def emit(text: str = "") -> None:
        lines.append(text)

    rng = np.random.default_rng(seed)
    emit("## Kinematics (Eq. 1-4): servo angle -> finger angle, opening radius, cutter angle\n")
    emit("| phi [deg] | theta [deg] | r [mm] | beta [deg] |")
    emit("|---:|---:|---:|---:|")
    for phi_deg in (-30, -15, 0, 5, 10, 15, 20, 25, 28.3):
        phi = deg(phi_deg)
        emit(
            f"| {phi_deg:6.1f} | {to_deg(finger_angle(phi)):6.2f} | {to_mm(opening_radius(phi)):6.2f} "
            f"| {to_deg(cutter_angle(phi)):6.2f} |"
        )

    emit("\n## IR sensing under changing sunlight (Fig. 5), berry at 12 mm, 10 s at 50 ms\n")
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
        emit(
            f"- LED filter {'on ' if led_filter else 'off'}: distance read {to_mm(np.mean(est)):6.2f} "
            f"+/- {to_mm(np.std(est)):5.2f} mm (truth 12.00 mm)"
        )

    emit("\n## Section localisation (Eq. 5-9) through the full sensor chain\n")
    emit("| D_max [mm] | true offset (x, y) [mm] | estimate (x, y) [mm] | D_sec est. [mm] | offset_z for 10 mm stem [mm] |")
    emit("|---:|---|---|---:|---:|")
    for _ in range(berries):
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
            emit(f"| {to_mm(dmax):5.1f} | ({to_mm(cx):5.2f}, {to_mm(cy):5.2f}) | no estimate: {estimate.reason} | | |")
            continue
        l_sg = section_height(float(measured[0]), theta)
        oz = stem_offset_z(mm(10), estimate.diameter, l_sg, dmax)
        emit(
            f"| {to_mm(dmax):5.1f} | ({to_mm(cx):5.2f}, {to_mm(cy):5.2f}) | ({to_mm(estimate.offset_x):5.2f}, "
            f"{to_mm(estimate.offset_y):5.2f}) | {to_mm(estimate.diameter):5.2f} (true {to_mm(section):5.2f}) "
            f"| {to_mm(oz):6.2f} |"
        )
    return "\n".join(lines)


__all__ = ["device_report"]
