"""The berry shape model (paper Table I, Eq. 12) and the stem-length correction (Eq. 11-13)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from berry_env.berry import CONE_APEX_ANGLE, PRINTED_EQ12_LENGTH_RATIO, BerryShape
from berry_env.gripper import DEFAULT_GEOMETRY as G
from berry_env.perception import section_height, stem_offset_z
from berry_env.units import deg, mm

diameters = st.floats(min_value=0.018, max_value=0.050)


def test_table_one_ratios():
    b = BerryShape(mm(35))
    assert b.shoulder_diameter / b.cal_diameter == pytest.approx(1.11)
    assert b.shoulder_diameter / b.top_length == pytest.approx(1.81)
    assert CONE_APEX_ANGLE == pytest.approx(deg(52.72))


def test_corrected_eq12_gives_a_conical_berry():
    b = BerryShape(mm(35))
    assert b.length / b.shoulder_diameter == pytest.approx(1.46, abs=0.01)
    # the printed form would give a berry shorter than it is wide
    assert PRINTED_EQ12_LENGTH_RATIO == pytest.approx(0.78, abs=0.01)
    # the cone's half-angle is gamma/2: radius falls by tan(gamma/2) per unit height
    d = np.array([b.top_length + 0.002, b.top_length + 0.010])
    slope = -np.diff(b.radius_at_depth(d))[0] / np.diff(d)[0]
    assert slope == pytest.approx(math.tan(CONE_APEX_ANGLE / 2))


@settings(max_examples=100, deadline=None)
@given(diameters, st.floats(min_value=0.05, max_value=1.0))
def test_section_round_trip(dmax, frac):
    b = BerryShape(dmax)
    dsec = frac * b.shoulder_diameter
    depth = b.depth_of_section(dsec)
    assert b.shoulder_depth <= depth <= b.length
    assert 2 * b.radius_at_depth(depth) == pytest.approx(dsec, rel=1e-9, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(diameters)
def test_profile_is_c1_and_peaks_at_the_shoulder(dmax):
    b = BerryShape(dmax)
    h = np.linspace(0, b.length, 4001)
    r = b.radius_at_depth(h)
    assert r.max() == pytest.approx(dmax / 2, rel=1e-4)
    assert h[np.argmax(r)] == pytest.approx(b.shoulder_depth, abs=b.length / 2000)
    eps = 1e-7
    left = (b.radius_at_depth(b.top_length) - b.radius_at_depth(b.top_length - eps)) / eps
    right = (b.radius_at_depth(b.top_length + eps) - b.radius_at_depth(b.top_length)) / eps
    assert left == pytest.approx(right, rel=1e-3)
    assert b.section_to_cal_length(b.cal_diameter) == pytest.approx(0.0, abs=1e-12)


def test_volume_matches_numerical_integration():
    b = BerryShape(mm(30))
    h = np.linspace(0, b.length, 200001)
    numeric = np.trapezoid(np.pi * b.radius_at_depth(h) ** 2, h)
    assert b.volume() == pytest.approx(numeric, rel=1e-6)
    # a 30 mm berry weighs ~15 g at ~1 g/cm^3
    assert 10e-6 < b.volume() < 20e-6


def test_bad_diameters_are_rejected():
    with pytest.raises(ValueError, match="shoulder_diameter"):
        BerryShape(-0.01)
    with pytest.raises(ValueError, match="section diameter"):
        BerryShape(0.03).depth_of_section(0.0)


def test_section_height_eq11():
    theta = deg(70)
    assert section_height(0.0, theta) == pytest.approx(G.ir_mount_distance * math.sin(theta))
    assert section_height(0.01, theta) == pytest.approx(
        G.ir_mount_distance * math.sin(theta) - 0.01 * math.cos(theta)
    )


@settings(max_examples=100, deadline=None)
@given(diameters, st.floats(min_value=0.3, max_value=1.0), st.floats(0.0, 0.03), st.floats(0.0, 0.05))
def test_stem_offset_puts_the_cut_at_the_wanted_stem_length(dmax, frac, stem, l_sg):
    """After moving up by offset_z, the cutter is stem_length above the calyx (Eq. 13)."""
    b = BerryShape(dmax)
    dsec = frac * dmax
    offset = stem_offset_z(stem, dsec, l_sg, dmax)
    # berry geometry in the gripper frame before the move: the section is at l_SG
    calyx_height = l_sg + (b.depth_of_section(dsec) - 0.0)
    cut_after_move = G.cut_height + offset
    assert cut_after_move - calyx_height == pytest.approx(stem, abs=1e-12)


def test_stem_offset_rejects_bad_input():
    with pytest.raises(ValueError, match="stem_length"):
        stem_offset_z(-0.01, 0.02, 0.02, 0.03)
    with pytest.raises(ValueError, match="section_height"):
        stem_offset_z(0.01, 0.02, float("nan"), 0.03)
