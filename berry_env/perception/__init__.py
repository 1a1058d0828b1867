"""What the gripper senses: the IR sensor model, section localisation and stem-length control
(paper Sec. IV, Eq. 5-13)."""

from berry_env.perception.ir_sensor import (
    DEFAULT_IR_SPEC,
    REFLECTANCE,
    AmbientLight,
    IRCalibration,
    IRSensorSpec,
    read_counts,
    reflected_signal,
    relative_response,
)
from berry_env.perception.localisation import SectionEstimate, circle_through, locate_section, section_points
from berry_env.perception.stem_length import section_height, stem_offset_z

__all__ = [
    "DEFAULT_IR_SPEC",
    "REFLECTANCE",
    "AmbientLight",
    "IRCalibration",
    "IRSensorSpec",
    "SectionEstimate",
    "circle_through",
    "locate_section",
    "read_counts",
    "reflected_signal",
    "relative_response",
    "section_height",
    "section_points",
    "stem_offset_z",
]
