"""Kinematics (paper Eq. 1-4, Fig. 4) against the facts the paper states."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from berry_env.gripper import (
    DEFAULT_GEOMETRY,
    GripperGeometry,
    cutter_angle,
    finger_angle,
    opening_radius,
    servo_angle_for_cutter,
    servo_angle_for_opening,
)
from berry_env.units import deg, mm

G = DEFAULT_GEOMETRY


def test_end_points_match_the_paper():
    assert opening_radius(0.0) == 0.0
    assert opening_radius(deg(28.3)) == pytest.approx(mm(40.0), abs=1e-12)
    assert finger_angle(0.0) == pytest.approx(G.closed_finger_angle)


def test_opening_is_monotone_and_almost_linear():
    phi = np.linspace(0.0, G.max_servo_angle, 500)
    r = opening_radius(phi)
    assert np.all(np.diff(r) > 0)
    chord = G.max_opening_radius * phi / G.max_servo_angle
    # "almost linear" (Fig. 4): within 0.5 mm of the straight line over the whole range
    assert np.max(np.abs(r - chord)) < mm(0.5)


def test_vectorised_and_scalar_agree():
    phi = np.array([0.0, 0.1, 0.3, G.max_servo_angle])
    r = opening_radius(phi)
    assert isinstance(r, np.ndarray) and r.shape == (4,)
    assert [opening_radius(float(p)) for p in phi] == pytest.approx(r.tolist())
    assert isinstance(opening_radius(0.2), float)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=0.0, max_value=0.040))
def test_inverse_round_trip(r):
    phi = servo_angle_for_opening(r)
    assert 0.0 <= phi <= G.max_servo_angle
    assert opening_radius(phi) == pytest.approx(r, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=0.0, max_value=float(deg(28.3))))
def test_forward_then_inverse(phi):
    assert servo_angle_for_opening(opening_radius(phi)) == pytest.approx(phi, abs=1e-7)


def test_cutter_linear_on_the_negative_side_only():
    phi = np.linspace(G.min_servo_angle, 0.0, 50)
    beta = cutter_angle(phi)
    np.testing.assert_allclose(np.diff(beta) / np.diff(phi), -G.cutter_ratio)
    assert cutter_angle(0.2) == 0.0
    # fingers stay closed while the cutter runs: they never move together
    np.testing.assert_allclose(finger_angle(phi), G.closed_finger_angle)
    np.testing.assert_allclose(opening_radius(phi), 0.0)
    assert servo_angle_for_cutter(cutter_angle(-0.3)) == pytest.approx(-0.3)


@pytest.mark.parametrize("bad_r", [-0.001, 0.0401, 0.1])
def test_opening_out_of_range_names_value(bad_r):
    with pytest.raises(ValueError, match=r"opening radius r = .* mm is outside .*\[0, 40.0000\] mm"):
        servo_angle_for_opening(bad_r)


@pytest.mark.parametrize("fn", [finger_angle, opening_radius, cutter_angle])
@pytest.mark.parametrize("bad_phi", [deg(28.4), deg(-31.0), 2.0])
def test_servo_out_of_range_names_value(fn, bad_phi):
    with pytest.raises(ValueError, match=r"servo angle phi = .* deg is outside .*\[-30.0000, 28.3000\] deg"):
        fn(bad_phi)
    with pytest.raises(ValueError, match="servo angle"):
        fn(np.array([0.0, bad_phi]))


def test_nan_input_is_rejected():
    with pytest.raises(ValueError, match="finite"):
        opening_radius(float("nan"))


def test_fits_the_device():
    # 110 x 130 x 178 mm with the container (Sec. II)
    assert 2 * (G.joint_circle_radius + G.finger_thickness) <= mm(110)
    assert G.open_height + G.container_height <= mm(178)
    # the blades sit inside the closed fingers (hidden cutter)
    assert G.cutter_blade_radius <= G.closed_inner_radius(G.cut_height)
    assert 0 < G.cut_height < G.closed_tip_height


def test_geometry_documents_its_fields():
    import dataclasses

    source = open(GripperGeometry.__module__.replace(".", "/") + ".py").read()
    for f in dataclasses.fields(GripperGeometry):
        # every constant is followed by a docstring giving its symbol/unit and source
        start = source.index(f"    {f.name}:")
        assert '"""' in source[start : start + 400], f.name
    for name in ("joint_circle_radius", "finger_length", "ir_mount_distance", "cut_height"):
        assert hasattr(G, name)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"finger_length": mm(40)}, "finger_length"),
        ({"max_opening_radius": mm(60)}, "max_opening_radius"),
        ({"joint_circle_radius": -0.01}, "joint_circle_radius"),
        ({"cut_height": mm(50)}, "cut_height"),
        ({"body_width": mm(90)}, "body_width"),
        ({"min_servo_angle": 0.1}, "min_servo_angle"),
        ({"ir_mount_distance": mm(70)}, "ir_mount_distance"),
    ],
)
def test_impossible_geometry_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GripperGeometry(**kwargs)


def test_other_geometry_still_meets_its_constraint():
    g = GripperGeometry(max_opening_radius=mm(35.0), max_servo_angle=deg(25.0))
    assert opening_radius(deg(25.0), g) == pytest.approx(mm(35.0), abs=1e-12)
    assert servo_angle_for_opening(mm(20.0), g) == pytest.approx(
        float(servo_angle_for_opening(mm(20.0), g)), abs=0
    )
    assert math.isclose(opening_radius(servo_angle_for_opening(mm(20.0), g), g), mm(20.0), abs_tol=1e-9)
