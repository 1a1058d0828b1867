"""Servo angle -> finger angle -> opening radius, and the cutter (paper Eq. 1-4, Fig. 4).

All functions take and return SI units (rad, m), are vectorised over numpy
arrays (a scalar in gives a float out) and raise ValueError naming the value
and the valid range when asked for a point outside the mechanism's range.

One servo drives both mechanisms: phi > 0 pulls the finger cable (the cutter
stays open), phi < 0 pulls the cutter cable (the finger cable goes slack and
the torsion springs hold the fingers closed).  They never move together.
"""

from __future__ import annotations

import numpy as np

from berry_env import portable_math as pm
from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry
from berry_env.units import to_deg, to_mm

_RANGE_TOLERANCE = 1e-12  # rad or m: float round-off allowed at the range ends


def _as_array(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _out(arr: np.ndarray, like) -> float | np.ndarray:
    return float(arr) if np.ndim(like) == 0 else arr


def _check_servo_angle(phi: np.ndarray, geometry: GripperGeometry) -> None:
    lo, hi = geometry.min_servo_angle, geometry.max_servo_angle
    bad = (phi < lo - _RANGE_TOLERANCE) | (phi > hi + _RANGE_TOLERANCE)
    if np.any(bad):
        worst = np.asarray(phi)[bad].flat[0]
        raise ValueError(
            f"servo angle phi = {to_deg(float(worst)):.4f} deg is outside the servo's range "
            f"[{to_deg(lo):.4f}, {to_deg(hi):.4f}] deg"
        )


def cable_length(phi, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """D = |P'M| [m], the servo-side finger-cable length at servo angle phi [rad] (Eq. 1-2)."""
    phi_arr = _as_array(phi, "phi")
    psi = phi_arr - geometry.servo_horn_angle
    px = geometry.servo_horn_radius * pm.cos(psi)
    py = geometry.servo_horn_radius * pm.sin(psi)
    mx, my = geometry.cable_guide
    return _out(pm.hypot(px - mx, py - my), phi)


def finger_angle(phi, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """theta [rad], the finger angle over the joint plane at servo angle phi [rad] (Eq. 3).

    For phi <= 0 the finger cable is slack and the fingers rest closed at theta_0.
    """
    phi_arr = _as_array(phi, "phi")
    _check_servo_angle(phi_arr, geometry)
    opening = np.clip(phi_arr, 0.0, None)
    d = np.asarray(cable_length(opening, geometry))
    theta = (d - geometry.cable_rest_length) / geometry.finger_pulley_radius + geometry.closed_finger_angle
    theta = np.where(phi_arr > 0.0, theta, geometry.closed_finger_angle)
    return _out(theta, phi)


def opening_radius(phi, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """r [m], the radius of the fingers' opening at servo angle phi [rad] (Eq. 4).

    r = R - l_fin cos(theta); 0 at phi <= 0, r_max (40 mm) at phi_max (28.3 deg).
    """
    theta = np.asarray(finger_angle(phi, geometry))
    r = geometry.joint_circle_radius - geometry.finger_length * pm.cos(theta)
    # the closed tips meet on the axis: remove the 1e-17 m round-off left by acos/cos
    r = np.where(np.asarray(phi) > 0.0, np.maximum(r, 0.0), 0.0)
    return _out(r, phi)


def finger_angle_for_opening(r, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """theta [rad] that gives opening radius r [m] (Eq. 4 inverted)."""
    r_arr = _as_array(r, "opening radius r")
    _check_opening(r_arr, geometry)
    theta = pm.arccos((geometry.joint_circle_radius - r_arr) / geometry.finger_length)
    return _out(theta, r)


def _check_opening(r_arr: np.ndarray, geometry: GripperGeometry) -> None:
    bad = (r_arr < -_RANGE_TOLERANCE) | (r_arr > geometry.max_opening_radius + _RANGE_TOLERANCE)
    if np.any(bad):
        worst = r_arr[bad].flat[0]
        raise ValueError(
            f"opening radius r = {to_mm(float(worst)):.4f} mm is outside the gripper's range "
            f"[0, {to_mm(geometry.max_opening_radius):.4f}] mm"
        )


def servo_angle_for_opening(r, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """phi [rad] in [0, phi_max] that opens the fingers to radius r [m] (Eq. 1-4 inverted).

    Closed form: Eq. 4 gives theta, Eq. 3 the cable length D, and Eq. 1-2 a
    circle (P' on radius r_1 about o) cut with a circle (radius D about M).
    Of the two intersections the one on the servo's working branch is kept.
    """
    r_arr = _as_array(r, "opening radius r")
    _check_opening(r_arr, geometry)
    r_arr = np.clip(r_arr, 0.0, geometry.max_opening_radius)  # only the round-off tolerance above
    theta = pm.arccos((geometry.joint_circle_radius - r_arr) / geometry.finger_length)
    d = geometry.cable_rest_length + geometry.finger_pulley_radius * (theta - geometry.closed_finger_angle)
    mx, my = geometry.cable_guide
    m_norm = pm.hypot(mx, my)
    mu = pm.arctan2(my, mx)
    r1 = geometry.servo_horn_radius
    cos_arg = np.clip((r1**2 + m_norm**2 - d**2) / (2.0 * r1 * m_norm), -1.0, 1.0)
    spread = pm.arccos(cos_arg)
    candidates = np.stack([mu + spread, mu - spread]) + geometry.servo_horn_angle
    candidates = (candidates + np.pi) % (2.0 * np.pi) - np.pi
    # the working branch is the one that gives phi = 0 for r = 0
    phi = candidates[int(np.argmin(_branch_error(geometry)))]
    phi = np.clip(phi, 0.0, geometry.max_servo_angle)
    return _out(phi, r)


def _branch_error(geometry: GripperGeometry) -> np.ndarray:
    """|phi(r=0)| on each of the two circle-intersection branches, used to pick the working one."""
    mx, my = geometry.cable_guide
    m_norm = pm.hypot(mx, my)
    mu = pm.arctan2(my, mx)
    r1 = geometry.servo_horn_radius
    d = geometry.cable_rest_length
    spread = pm.arccos(np.clip((r1**2 + m_norm**2 - d**2) / (2.0 * r1 * m_norm), -1.0, 1.0))
    cands = np.array([mu + spread, mu - spread]) + geometry.servo_horn_angle
    cands = (cands + np.pi) % (2.0 * np.pi) - np.pi
    return np.abs(cands)


def cutter_angle(phi, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """beta [rad], the cutter blade angle at servo angle phi [rad] (Fig. 4, blue line).

    Linear for phi < 0 (beta = cutter_ratio * -phi); 0 (blades open) for phi >= 0.
    """
    if type(phi) is float and geometry.min_servo_angle <= phi <= geometry.max_servo_angle:
        # the gripper's motor update calls this whenever the servo moves: no arrays for one float
        return geometry.cutter_ratio * -phi if phi < 0.0 else 0.0
    phi_arr = _as_array(phi, "phi")
    _check_servo_angle(phi_arr, geometry)
    beta = geometry.cutter_ratio * np.clip(-phi_arr, 0.0, None)
    return _out(beta, phi)


def servo_angle_for_cutter(beta, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """phi [rad] (<= 0) that sets the cutter blade angle beta [rad] (inverse of ``cutter_angle``)."""
    beta_arr = _as_array(beta, "cutter angle beta")
    bad = (beta_arr < -_RANGE_TOLERANCE) | (beta_arr > geometry.max_cutter_angle + _RANGE_TOLERANCE)
    if np.any(bad):
        worst = beta_arr[bad].flat[0]
        raise ValueError(
            f"cutter angle beta = {to_deg(float(worst)):.4f} deg is outside the cutter's range "
            f"[0, {to_deg(geometry.max_cutter_angle):.4f}] deg"
        )
    return _out(-np.clip(beta_arr, 0.0, geometry.max_cutter_angle) / geometry.cutter_ratio, beta)
