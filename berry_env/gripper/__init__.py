"""The gripper's mechanism: its geometry and kinematics (paper Sec. III, Eq. 1-4)."""

from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry
from berry_env.gripper.kinematics import (
    cable_length,
    cutter_angle,
    finger_angle,
    finger_angle_for_opening,
    opening_radius,
    servo_angle_for_cutter,
    servo_angle_for_opening,
)

__all__ = [
    "DEFAULT_GEOMETRY",
    "GripperGeometry",
    "cable_length",
    "cutter_angle",
    "finger_angle",
    "finger_angle_for_opening",
    "opening_radius",
    "servo_angle_for_cutter",
    "servo_angle_for_opening",
]
