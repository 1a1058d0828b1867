"""The one strawberry shape model (paper Table I, Eq. 12), used by the simulated
berries and by the controller alike.

Paper, Sec. IV-B and Table I ("FAVORI" berries): the underpart is almost a
cone of apex angle gamma = 52.72 deg; D_max / D_cal = 1.11 and
D_max / S_hl = 1.81, where D_max is the shoulder (largest) diameter, D_cal the
diameter of the cone's top section and S_hl the distance from that section up
to the top of the berry (the calyx).

**Eq. 12 as printed is not used.**  The printed
``l_sec = 1/2 tan(gamma/2) (D_cal - D_sec)`` makes the cone's height grow
*with* tan(gamma/2): a blunter cone would be longer.  For a cone whose
half-apex angle is gamma/2 the radius shrinks by tan(gamma/2) per unit height,
so the height between sections D_cal and D_sec is

    l_sec = (D_cal - D_sec) / (2 tan(gamma/2)).

With the printed form a whole berry is 0.78 times as long as it is wide (a
flattened disc); with the corrected one 1.46 times, which is the shape of the
conical berries in the paper's Fig. 11 and of market strawberries.  We use the
corrected form everywhere (``PRINTED_EQ12_LENGTH_RATIO`` records the other
for the tests and the report).

Profile along the berry's axis, depth h measured down from the calyx plane:

* cap, 0 <= h <= S_hl: a parabola r(h) = D_max/2 - a (h - h_sh)^2 whose
  maximum D_max/2 is the shoulder at depth h_sh, reaching D_cal/2 at S_hl
  with the cone's slope (C1 join).  Solving the two join conditions gives
  S_hl - h_sh = 2 (R_max - R_cal) / tan(gamma/2) and a = tan(gamma/2) / (2 (S_hl - h_sh)).
  This is our choice of curve (the paper only fits the underpart); it leaves
  a flat top 0.69 D_max wide where the calyx sits.
* cone, S_hl <= h <= S_hl + L_cone: r(h) = D_cal/2 - (h - S_hl) tan(gamma/2),
  down to the tip, L_cone = D_cal / (2 tan(gamma/2)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env.units import deg, to_mm

CONE_APEX_ANGLE = deg(52.72)
"""gamma [rad]: apex angle of the berry's conical underpart.  Paper, Table I (mean)."""

SHOULDER_TO_CAL_RATIO = 1.11
"""D_max / D_cal [-].  Paper, Table I (mean)."""

SHOULDER_TO_TOP_RATIO = 1.81
"""D_max / S_hl [-].  Paper, Table I (mean)."""

_TAN_HALF = math.tan(CONE_APEX_ANGLE / 2.0)

PRINTED_EQ12_LENGTH_RATIO = 1.0 / SHOULDER_TO_TOP_RATIO + 0.5 * _TAN_HALF / SHOULDER_TO_CAL_RATIO
"""Length / D_max of a berry built with Eq. 12 as printed (0.78): the inconsistency we correct."""


@dataclass(frozen=True)
class BerryShape:
    """The strawberry of shoulder diameter ``shoulder_diameter`` (D_max) [m], axis vertical, calyx on top."""

    shoulder_diameter: float

    def __post_init__(self) -> None:
        d = self.shoulder_diameter
        if not (isinstance(d, (int, float)) and math.isfinite(d) and 0.0 < d < 0.2):
            raise ValueError(f"BerryShape.shoulder_diameter must be in (0, 0.2) m, got {d!r}")

    # --- Table I and Eq. 12 ---------------------------------------------
    @property
    def cal_diameter(self) -> float:
        """D_cal [m]: diameter of the top section of the conical underpart (Eq. 12)."""
        return self.shoulder_diameter / SHOULDER_TO_CAL_RATIO

    @property
    def top_length(self) -> float:
        """S_hl [m]: from the D_cal section up to the calyx plane (Eq. 12)."""
        return self.shoulder_diameter / SHOULDER_TO_TOP_RATIO

    @property
    def cone_length(self) -> float:
        """[m] height of the conical underpart, D_cal section to the tip."""
        return self.cal_diameter / (2.0 * _TAN_HALF)

    @property
    def length(self) -> float:
        """[m] calyx plane to tip (1.46 D_max)."""
        return self.top_length + self.cone_length

    @property
    def shoulder_depth(self) -> float:
        """h_sh [m]: depth of the widest section below the calyx plane."""
        return self.top_length - self._cap_half_span

    @property
    def _cap_half_span(self) -> float:
        return 2.0 * (self.shoulder_diameter - self.cal_diameter) / 2.0 / _TAN_HALF

    @property
    def _cap_curvature(self) -> float:
        return _TAN_HALF / (2.0 * self._cap_half_span)

    @property
    def top_diameter(self) -> float:
        """[m] diameter of the flat top at the calyx plane."""
        return 2.0 * float(self.radius_at_depth(0.0))

    def radius_at_depth(self, depth):
        """Section radius [m] at ``depth`` [m] below the calyx plane; 0 outside the berry."""
        h = np.asarray(depth, dtype=float)
        cap = self.shoulder_diameter / 2.0 - self._cap_curvature * (h - self.shoulder_depth) ** 2
        cone = self.cal_diameter / 2.0 - (h - self.top_length) * _TAN_HALF
        r = np.where(h <= self.top_length, cap, cone)
        r = np.where((h < 0.0) | (h > self.length), 0.0, np.maximum(r, 0.0))
        return float(r) if np.ndim(depth) == 0 else r

    def depth_of_section(self, section_diameter):
        """Depth [m] below the calyx plane of the section of diameter D_sec on the
        berry's *lower* side (below the shoulder), where the IR beams of a gripper
        rising from below meet it.

        D_sec >= D_max is the shoulder itself.  Raises ValueError for D_sec <= 0.
        """
        dsec = np.asarray(section_diameter, dtype=float)
        if np.any(~np.isfinite(dsec)) or np.any(dsec <= 0):
            raise ValueError(f"section diameter must be a finite number > 0 m, got {section_diameter!r}")
        dsec = np.minimum(dsec, self.shoulder_diameter)
        on_cone = self.top_length + (self.cal_diameter - dsec) / (2.0 * _TAN_HALF)
        drop = np.sqrt(np.maximum(self.shoulder_diameter / 2.0 - dsec / 2.0, 0.0) / self._cap_curvature)
        on_cap = self.shoulder_depth + drop
        out = np.where(dsec <= self.cal_diameter, on_cone, on_cap)
        return float(out) if np.ndim(section_diameter) == 0 else out

    def section_to_cal_length(self, section_diameter):
        """l_sec [m]: height from the section D_sec up to the D_cal section (Eq. 12, corrected).

        On the cone this is (D_cal - D_sec) / (2 tan(gamma/2)); for a section
        between D_cal and the shoulder it is negative (the section is above D_cal).
        """
        return self.depth_of_section(section_diameter) - self.top_length

    def volume(self) -> float:
        """[m^3] volume of the solid of revolution (cap parabola + cone), exact."""
        a = self._cap_curvature
        rm = self.shoulder_diameter / 2.0
        # integral of pi (rm - a u^2)^2 du over u = h - h_sh from -h_sh to S_hl - h_sh
        lo, hi = -self.shoulder_depth, self.top_length - self.shoulder_depth

        def antiderivative(u: float) -> float:
            return rm**2 * u - 2.0 * rm * a * u**3 / 3.0 + a**2 * u**5 / 5.0

        cap = math.pi * (antiderivative(hi) - antiderivative(lo))
        cone = math.pi / 3.0 * (self.cal_diameter / 2.0) ** 2 * self.cone_length
        return cap + cone

    def profile(self, points: int = 24) -> tuple[np.ndarray, np.ndarray]:
        """(depth, radius) [m] along the axis, calyx plane to tip, for building a mesh."""
        if points < 3:
            raise ValueError(f"BerryShape.profile needs >= 3 points, got {points!r}")
        depth = np.linspace(0.0, self.length, points)
        return depth, np.asarray(self.radius_at_depth(depth))

    def __str__(self) -> str:
        return (
            f"BerryShape(D_max={to_mm(self.shoulder_diameter):.1f} mm, length={to_mm(self.length):.1f} mm, "
            f"D_cal={to_mm(self.cal_diameter):.1f} mm, S_hl={to_mm(self.top_length):.1f} mm)"
        )
