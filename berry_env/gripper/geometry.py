"""The one home of every constant of the gripper's mechanism (SI units).

The paper (Xiong, From & Isler, ICRA 2018, Sec. II-III and Fig. 3) prints the
kinematic equations (Eq. 1-4) but not the values of their constants.  It does
state three facts that constrain them:

* the device with its container measures 110 x 130 x 178 mm;
* the opening radius ``r`` goes from 0 to 40 mm as the servo angle ``phi`` goes
  from 0 to 28.3 deg;
* that curve is "almost linear" (Fig. 4).

The values below are a physically plausible set chosen by us to meet exactly
those facts.  Where a value is fixed by the paper, the field says so; where it
is ours, the field says why.  Three quantities are *derived* rather than chosen,
so that they can never contradict the constraints:

* ``closed_finger_angle`` (theta_0): the finger angle at which the finger tips
  meet on the axis, i.e. ``r(0) = 0``  ->  ``theta_0 = acos(R / l_fin)``;
* ``cable_rest_length`` (l_PM): the servo-side cable length at ``phi = 0`` (Eq. 2);
* ``finger_pulley_radius`` (r_2): the radius that makes ``r(28.3 deg) = 40 mm``
  (Eq. 3-4 solved for r_2).

Frames: the gripper frame has its origin at the centre of the finger-joint
circle, z up (along the gripper axis, towards the berry), x and y in the joint
plane.  IR sensor 1 sits at +y, sensors 2 and 3 at 210 and 330 deg, as in Eq. 7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from berry_env.units import deg, mm, to_deg, to_mm


@dataclass(frozen=True)
class GripperGeometry:
    """Every constant of the cable-driven gripper's mechanism, in SI units.

    Symbols follow the paper (Fig. 3, Fig. 6, Eq. 1-13).  Construct with
    keyword overrides to study another design; ``__post_init__`` rejects
    impossible combinations with a ValueError that names the value.
    """

    # --- fingers (Eq. 4, 6) -------------------------------------------------
    joint_circle_radius: float = mm(50.0)
    """R [m]: radius of the circle of finger joints.  Ours: the largest ring
    that, with ``finger_thickness``, fits the device's 110 mm width."""

    finger_length: float = mm(65.0)
    """l_fin [m]: finger length, joint to tip.  Ours: with R = 50 mm it gives a
    closed-finger angle of 39.7 deg, so the closed fingers form a cone whose
    inside still clears the top of a 45 mm berry hanging 10 mm below the cut."""

    finger_width: float = mm(16.0)
    """[m] width of an active finger (tangential).  Ours: three 16 mm active
    fingers plus three cover fingers close the ring at R = 50 mm."""

    finger_thickness: float = mm(4.0)
    """[m] finger wall thickness (3D-printed PLA).  Ours, typical for FDM parts."""

    # --- servo-side cable geometry (Eq. 1-3) -------------------------------
    servo_horn_radius: float = mm(14.0)
    """r_1 [m]: radius at which the finger cable is fixed on the servo's
    cylindrical connector.  Ours, chosen with ``servo_horn_angle``,
    ``cable_guide_x`` and ``cable_guide_y`` to make r(phi) near-linear
    (max 0.4 mm off the straight line over 0-28.3 deg)."""

    servo_horn_angle: float = deg(83.0)
    """alpha [rad]: initial angle of oP to the x-axis (Eq. 1).  Ours (see r_1)."""

    cable_guide_x: float = mm(14.0)
    """d_2 [m]: x-offset of the cable-housing exit M = (-d_2, d_1) from the servo
    axis o (Eq. 2).  Ours (see r_1)."""

    cable_guide_y: float = mm(2.0)
    """d_1 [m]: y-offset of the cable-housing exit M (Eq. 2).  Ours (see r_1)."""

    # --- servo range and the constraint from the paper ---------------------
    max_opening_radius: float = mm(40.0)
    """r_max [m]: largest opening radius.  Paper, Sec. III: r in [0, 40 mm]."""

    max_servo_angle: float = deg(28.3)
    """phi_max [rad]: servo angle at which r = r_max.  Paper, Sec. III."""

    min_servo_angle: float = deg(-30.0)
    """phi_min [rad]: servo angle at which the cutter blades are fully closed
    (phi < 0 drives the cutter).  Ours: a hobby servo's +-30 deg either side
    of centre with ``cutter_ratio`` gives the 45 deg blade stroke."""

    # --- cutter (Fig. 2, Fig. 4 blue line) ---------------------------------
    cutter_ratio: float = 1.5
    """d beta / d(-phi) [-]: the cutter blade angle is linear in phi for
    phi < 0 (paper, Fig. 4).  Ours: servo connector radius r_1 over a
    9.3 mm cutter drive gear."""

    cut_height: float = mm(36.0)
    """l_GR [m]: height of the cutting position over the finger-joint plane
    (Eq. 13).  Ours: 5.5 mm below the closed finger tips (41.5 mm), where the
    closed fingers' inside radius is 6.6 mm, so the blades are hidden inside."""

    cutter_blade_radius: float = mm(6.0)
    """[m] reach of the curved blades from the gripper axis when open.  Ours:
    inside the 6.6 mm inner radius of the closed fingers at ``cut_height``."""

    # --- IR sensing (Eq. 5-7, 11) ------------------------------------------
    ir_mount_distance: float = mm(30.0)
    """S [m]: distance of the IR sensor centre along the finger from its joint
    (Eq. 6).  Ours: mid-finger, as drawn in the paper's Fig. 6."""

    ir_sensor_azimuths: tuple[float, float, float] = (deg(90.0), deg(210.0), deg(330.0))
    """[rad] azimuths of the three active fingers carrying IR sensors 1, 2, 3
    in the gripper frame.  Paper, Eq. 7: D_1 on +y, D_2 and D_3 at -+30 deg
    below the x-axis."""

    # --- body and container (Sec. II) --------------------------------------
    body_width: float = mm(110.0)
    """[m] overall width of the device.  Paper, Sec. II."""

    body_depth: float = mm(130.0)
    """[m] overall depth of the device (servo side).  Paper, Sec. II."""

    body_height: float = mm(178.0)
    """[m] overall height with the container.  Paper, Sec. II."""

    container_height: float = mm(105.0)
    """[m] height of the container below the finger-joint plane.  Ours: what
    remains of the 178 mm once the open fingers (64 mm) and a 9 mm joint ring
    are taken off."""

    container_radius: float = mm(48.0)
    """[m] inner radius of the cylindrical container.  Ours: just inside R."""

    def __post_init__(self) -> None:
        positive = (
            "joint_circle_radius", "finger_length", "finger_width", "finger_thickness",
            "servo_horn_radius", "max_opening_radius", "max_servo_angle", "cutter_ratio",
            "cut_height", "cutter_blade_radius", "ir_mount_distance", "body_width",
            "body_depth", "body_height", "container_height", "container_radius",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"GripperGeometry.{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.min_servo_angle) and self.min_servo_angle < 0):
            raise ValueError(
                f"GripperGeometry.min_servo_angle must be < 0 (the cutter side), got "
                f"{to_deg(self.min_servo_angle):.3f} deg"
            )
        if self.finger_length <= self.joint_circle_radius:
            raise ValueError(
                f"impossible geometry: finger_length {to_mm(self.finger_length):.2f} mm must exceed "
                f"joint_circle_radius {to_mm(self.joint_circle_radius):.2f} mm, or the finger tips "
                "cannot meet on the axis"
            )
        if self.max_opening_radius >= self.joint_circle_radius:
            raise ValueError(
                f"impossible geometry: max_opening_radius {to_mm(self.max_opening_radius):.2f} mm must be "
                f"below joint_circle_radius {to_mm(self.joint_circle_radius):.2f} mm"
            )
        if self.ir_mount_distance >= self.finger_length:
            raise ValueError(
                f"impossible geometry: ir_mount_distance {to_mm(self.ir_mount_distance):.2f} mm must be "
                f"shorter than finger_length {to_mm(self.finger_length):.2f} mm"
            )
        if self.cut_height >= self.closed_tip_height:
            raise ValueError(
                f"impossible geometry: cut_height {to_mm(self.cut_height):.2f} mm must be below the closed "
                f"finger tips at {to_mm(self.closed_tip_height):.2f} mm"
            )
        if self.cutter_blade_radius > self.closed_inner_radius(self.cut_height):
            raise ValueError(
                f"impossible geometry: cutter_blade_radius {to_mm(self.cutter_blade_radius):.2f} mm does not "
                f"fit inside the closed fingers ({to_mm(self.closed_inner_radius(self.cut_height)):.2f} mm "
                "at cut_height): the blades would not be hidden"
            )
        outer = 2.0 * (self.joint_circle_radius + self.finger_thickness)
        if outer > self.body_width + 1e-12:
            raise ValueError(
                f"impossible geometry: the finger ring is {to_mm(outer):.1f} mm wide, more than "
                f"body_width {to_mm(self.body_width):.1f} mm"
            )
        if self.container_radius >= self.joint_circle_radius:
            raise ValueError(
                f"impossible geometry: container_radius {to_mm(self.container_radius):.2f} mm must be inside "
                f"joint_circle_radius {to_mm(self.joint_circle_radius):.2f} mm"
            )
        if self.open_height + self.container_height > self.body_height + 1e-12:
            raise ValueError(
                f"impossible geometry: open fingers ({to_mm(self.open_height):.1f} mm) plus container "
                f"({to_mm(self.container_height):.1f} mm) exceed body_height {to_mm(self.body_height):.1f} mm"
            )
        if not self.finger_pulley_radius > 0:
            raise ValueError(
                "impossible geometry: the cable geometry (servo_horn_radius, servo_horn_angle, cable_guide_x, "
                f"cable_guide_y) shortens the cable as phi grows (r_2 = {self.finger_pulley_radius!r}); "
                "the servo could not open the fingers"
            )

    # --- derived constants --------------------------------------------------
    @property
    def closed_finger_angle(self) -> float:
        """theta_0 [rad]: finger angle with the tips on the axis, r(0) = 0 (Eq. 4)."""
        return math.acos(self.joint_circle_radius / self.finger_length)

    @property
    def open_finger_angle(self) -> float:
        """theta_max [rad]: finger angle at the largest opening r_max (Eq. 4 inverted)."""
        return math.acos((self.joint_circle_radius - self.max_opening_radius) / self.finger_length)

    @property
    def cable_guide(self) -> tuple[float, float]:
        """M [m]: the cable-housing exit point (-d_2, d_1) in the servo frame (Eq. 2)."""
        return (-self.cable_guide_x, self.cable_guide_y)

    @property
    def cable_rest_length(self) -> float:
        """l_PM [m]: servo-side cable length P'M at phi = 0 (Eq. 1-2)."""
        px = self.servo_horn_radius * math.cos(-self.servo_horn_angle)
        py = self.servo_horn_radius * math.sin(-self.servo_horn_angle)
        mx, my = self.cable_guide
        return math.hypot(px - mx, py - my)

    @property
    def finger_pulley_radius(self) -> float:
        """r_2 [m]: finger pulley radius that makes r(phi_max) = r_max (Eq. 1-4).

        Derived so that the paper's stated end point holds exactly.
        """
        px = self.servo_horn_radius * math.cos(self.max_servo_angle - self.servo_horn_angle)
        py = self.servo_horn_radius * math.sin(self.max_servo_angle - self.servo_horn_angle)
        mx, my = self.cable_guide
        pulled = math.hypot(px - mx, py - my) - self.cable_rest_length
        return pulled / (self.open_finger_angle - self.closed_finger_angle)

    @property
    def closed_tip_height(self) -> float:
        """[m] height of the closed finger tips over the joint plane."""
        return self.finger_length * math.sin(self.closed_finger_angle)

    @property
    def open_height(self) -> float:
        """[m] height of the finger tips over the joint plane at the largest opening."""
        return self.finger_length * math.sin(self.open_finger_angle)

    @property
    def max_cutter_angle(self) -> float:
        """beta_max [rad]: blade angle with the cutter fully closed (phi = phi_min)."""
        return self.cutter_ratio * (-self.min_servo_angle)

    def closed_inner_radius(self, height: float) -> float:
        """[m] radius of the cone formed by the closed fingers at ``height`` over the joint plane."""
        return self.joint_circle_radius * (1.0 - height / self.closed_tip_height)


DEFAULT_GEOMETRY = GripperGeometry()
"""The geometry every environment and controller uses unless told otherwise."""
