"""How far to move the gripper up so the cut leaves the wanted stem on the berry (paper Eq. 11-13).

Heights are measured up the gripper axis from the finger-joint plane.  The
IR beam of sensor 1 meets the berry at the sensed section, l_SG above the
joints (Eq. 11); the shape model (``BerryShape``) gives the distance from that
section up to the calyx (l_sec + S_hl, Eq. 12); the stem is to be cut l_stem
above the calyx, and the cutter sits at l_GR (``GripperGeometry.cut_height``).
"""

from __future__ import annotations

import math

import numpy as np

from berry_env import portable_math as pm
from berry_env.berry.shape import BerryShape
from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry


def section_height(mdp1, theta, geometry: GripperGeometry = DEFAULT_GEOMETRY):
    """l_SG [m]: height over the joint plane where beam 1 meets the berry (Eq. 11, corrected).

    l_SG = S sin(theta) - mdp_1 cos(theta).  The paper prints "S mdp_1 cos(theta)":
    the extra S is a misprint, since the beam is perpendicular to the finger, its
    vertical drop over a length mdp_1 is mdp_1 cos(theta) (and the printed term
    would not even be a length).
    """
    mdp1 = np.asarray(mdp1, dtype=float)
    if np.any(~np.isfinite(mdp1)) or np.any(mdp1 < 0):
        raise ValueError(f"section_height: beam distance mdp1 must be a finite number >= 0 m, got {mdp1!r}")
    out = geometry.ir_mount_distance * pm.sin(theta) - mdp1 * pm.cos(theta)
    return float(out) if np.ndim(out) == 0 else out


def stem_offset_z(
    stem_length: float,
    section_diameter: float,
    section_height_m: float,
    shoulder_diameter: float,
    geometry: GripperGeometry = DEFAULT_GEOMETRY,
) -> float:
    """offset_z [m]: how far to raise the gripper so the cut leaves ``stem_length`` of stem (Eq. 13).

    offset_z = l_stem + S_hl + l_sec - (l_GR - l_SG), with S_hl and l_sec from
    the shape of a berry of shoulder diameter D_max (Eq. 12, corrected form;
    see ``berry_env.berry.shape``).  Positive means move up.

    ``stem_length`` l_stem [m], ``section_diameter`` D_sec [m] (Eq. 9),
    ``section_height_m`` l_SG [m] (Eq. 11), ``shoulder_diameter`` D_max [m].
    """
    for name, value in (("stem_length", stem_length), ("section_height", section_height_m)):
        if not math.isfinite(value):
            raise ValueError(f"stem_offset_z: {name} must be finite, got {value!r}")
    if stem_length < 0:
        raise ValueError(f"stem_offset_z: stem_length must be >= 0 m, got {stem_length!r}")
    shape = BerryShape(float(shoulder_diameter))
    l_sec = shape.section_to_cal_length(float(section_diameter))
    return stem_length + shape.top_length + l_sec - (geometry.cut_height - section_height_m)
