"""Where the berry's section is inside the gripper, from the three IR beams (paper Eq. 5-9).

Each sensor i sits at distance S along its finger (finger angle theta) and
looks perpendicular to the finger, inward and down.  Its beam distance mdp_i
projects onto the joint plane as md_i = mdp_i sin(theta) (Eq. 5); the sensor's
own radius is l = R - S cos(theta) (Eq. 6); so the three points where the
beams meet the berry are D_1..D_3 (Eq. 7), and the circle through them (Eq.
8-9) is the berry's section: its centre Q = (offset_x, offset_y) and diameter
D_sec, in the gripper frame (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry

_COLLINEAR_TOLERANCE = 1e-9
"""[-] |bd - ea| relative to the size of its terms below which D_1, D_2, D_3 count
as collinear (no unique circle)."""


@dataclass(frozen=True)
class SectionEstimate:
    """The berry section seen by the three IR beams, in the gripper frame (SI units).

    ``valid`` is False when no estimate exists (a sensor sees nothing, the
    points are collinear, or the circle cannot be inside the gripper); then
    ``reason`` says why and the numeric fields are 0.0, never NaN.
    """

    valid: bool
    offset_x: float = 0.0
    """Q_x [m] (Eq. 9)."""
    offset_y: float = 0.0
    """Q_y [m] (Eq. 9)."""
    diameter: float = 0.0
    """D_sec [m] (Eq. 9)."""
    reason: str = ""

    @classmethod
    def none(cls, reason: str) -> SectionEstimate:
        """The explicit "no estimate" result."""
        return cls(valid=False, reason=reason)


def section_points(mdp, theta: float, geometry: GripperGeometry = DEFAULT_GEOMETRY) -> np.ndarray:
    """D_1, D_2, D_3 [m] as a (3, 2) array in the gripper frame (Eq. 5-7).

    ``mdp`` are the beam distances of sensors 1, 2, 3 [m]; ``theta`` the finger angle [rad].
    """
    mdp = np.asarray(mdp, dtype=float)
    md = mdp * math.sin(theta)  # Eq. 5
    ring = geometry.joint_circle_radius - geometry.ir_mount_distance * math.cos(theta)  # Eq. 6
    radial = ring - md
    c30, s30 = math.cos(math.pi / 6.0), math.sin(math.pi / 6.0)
    return np.array(  # Eq. 7
        [
            [0.0, radial[0]],
            [-c30 * radial[1], -s30 * radial[1]],
            [c30 * radial[2], -s30 * radial[2]],
        ]
    )


def circle_through(points: np.ndarray) -> tuple[float, float, float] | None:
    """Centre (x, y) and diameter [m] of the circle through three points (Eq. 8-9); None if collinear."""
    (x1, y1), (x2, y2), (x3, y3) = np.asarray(points, dtype=float)
    a = 2.0 * (x2 - x1)  # Eq. 8
    b = 2.0 * (y2 - y1)
    c = x2**2 + y2**2 - x1**2 - y1**2
    d = 2.0 * (x3 - x2)
    e = 2.0 * (y3 - y2)
    f = x3**2 + y3**2 - x2**2 - y2**2
    den = b * d - e * a
    scale = max(abs(a), abs(b)) * max(abs(d), abs(e))
    if scale == 0.0 or abs(den) <= _COLLINEAR_TOLERANCE * scale:
        return None
    qx = (b * f - e * c) / den  # Eq. 9
    qy = (d * c - a * f) / den
    diameter = 2.0 * math.hypot(qx - x1, qy - y1)
    return qx, qy, diameter


def locate_section(mdp, theta: float, geometry: GripperGeometry = DEFAULT_GEOMETRY) -> SectionEstimate:
    """The berry section's centre offset and diameter [m] from the three beam distances (Eq. 5-9).

    ``mdp``: the beam distances [m] of IR sensors 1, 2, 3 in the order of Eq. 7
    (sensor 1 on +y); ``inf``, ``nan`` or ``None`` for a sensor that sees nothing.
    ``theta``: the finger angle [rad] (``berry_env.gripper.finger_angle``).
    Returns a ``SectionEstimate``; degenerate input gives ``valid=False``.
    Raises ValueError only for input that no sensor can produce (wrong count,
    negative distance, a finger angle outside (0, pi/2]).
    """
    if np.ndim(mdp) != 1 or len(mdp) != 3:
        raise ValueError(f"locate_section needs 3 beam distances (sensors 1, 2, 3), got {mdp!r}")
    values = [np.inf if v is None else v for v in list(mdp)]
    try:
        dist = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"locate_section: beam distances must be numbers, got {mdp!r}") from exc
    theta_f = float(theta)
    if not (math.isfinite(theta_f) and 0.0 < theta_f <= math.pi / 2.0):
        raise ValueError(f"locate_section: finger angle theta must be in (0, pi/2] rad, got {theta!r}")
    if np.any(dist[np.isfinite(dist)] < 0.0):
        raise ValueError(f"locate_section: beam distances must be >= 0 m, got {mdp!r}")
    blind = [i + 1 for i in range(3) if not math.isfinite(dist[i])]
    if blind:
        return SectionEstimate.none(f"IR sensor(s) {blind} see nothing")
    points = section_points(dist, theta_f, geometry)
    circle = circle_through(points)
    if circle is None:
        return SectionEstimate.none("the three detected points are collinear")
    qx, qy, diameter = circle
    if math.hypot(qx, qy) + diameter / 2.0 > geometry.joint_circle_radius:
        return SectionEstimate.none(
            f"the fitted section (diameter {diameter * 1e3:.1f} mm at {math.hypot(qx, qy) * 1e3:.1f} mm "
            "off-axis) does not fit inside the finger ring"
        )
    return SectionEstimate(valid=True, offset_x=qx, offset_y=qy, diameter=diameter)
