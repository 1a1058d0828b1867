"""Section localisation (paper Eq. 5-9) recovers known circles from synthetic beams."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from berry_env.gripper import DEFAULT_GEOMETRY as G
from berry_env.gripper import finger_angle, servo_angle_for_opening
from berry_env.perception import locate_section
from berry_env.units import mm


def synthetic_beams(cx, cy, radius, theta):
    """Beam distances mdp_i [m] of sensors 1-3 onto a vertical circle (centre, radius),
    inf where a beam misses; built from the geometry, independently of Eq. 7."""
    ring = G.joint_circle_radius - G.ir_mount_distance * math.cos(theta)
    out = []
    for az in G.ir_sensor_azimuths:
        u = np.array([math.cos(az), math.sin(az)])
        p = ring * u
        # solve |p - t u - c| = radius for the smallest t >= 0
        w = p - np.array([cx, cy])
        b = -2 * w @ u
        c = w @ w - radius**2
        disc = b * b - 4 * c
        if disc < 0:
            out.append(math.inf)
            continue
        t = (-b - math.sqrt(disc)) / 2
        out.append(t / math.sin(theta) if t >= 0 else math.inf)
    return out


def test_centred_berry():
    theta = finger_angle(servo_angle_for_opening(mm(25)))
    est = locate_section(synthetic_beams(0.0, 0.0, mm(15), theta), theta)
    assert est.valid
    assert est.offset_x == pytest.approx(0.0, abs=1e-12)
    assert est.offset_y == pytest.approx(0.0, abs=1e-12)
    assert est.diameter == pytest.approx(mm(30), rel=1e-9)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(min_value=0.005, max_value=0.040),  # opening radius
    st.floats(min_value=0.05, max_value=0.95),  # berry radius as a fraction of the opening
    st.floats(min_value=0.0, max_value=1.0),  # off-centre as a fraction of the room left
    st.floats(min_value=0.0, max_value=2 * math.pi),
)
def test_recovers_off_centre_circles_up_to_the_ring(opening, rfrac, ofrac, direction):
    theta = finger_angle(servo_angle_for_opening(opening))
    ring = G.joint_circle_radius - G.ir_mount_distance * math.cos(theta)
    radius = rfrac * min(opening, ring)
    off = ofrac * (ring - radius)  # up to touching the sensors' ring
    cx, cy = off * math.cos(direction), off * math.sin(direction)
    beams = synthetic_beams(cx, cy, radius, theta)
    est = locate_section(beams, theta)
    if not all(math.isfinite(b) for b in beams):
        assert not est.valid and "see nothing" in est.reason
        return
    assume(est.valid)  # near-collinear hits (a tiny circle at the ring) are reported as no estimate
    assert est.offset_x == pytest.approx(cx, abs=1e-9)
    assert est.offset_y == pytest.approx(cy, abs=1e-9)
    assert est.diameter == pytest.approx(2 * radius, abs=1e-9)


def test_every_result_is_finite():
    rng = np.random.default_rng(0)
    theta = finger_angle(servo_angle_for_opening(mm(30)))
    for _ in range(2000):
        beams = rng.uniform(0, 0.06, 3)
        beams[rng.random(3) < 0.1] = np.inf
        est = locate_section(beams, theta)
        assert all(math.isfinite(v) for v in (est.offset_x, est.offset_y, est.diameter))
        assert est.valid or est.reason


def test_blind_sensor_gives_no_estimate():
    theta = 1.2
    for blind in (None, math.inf, math.nan):
        est = locate_section([0.01, blind, 0.01], theta)
        assert not est.valid and "[2]" in est.reason
        assert est.offset_x == 0.0 and est.diameter == 0.0


def test_collinear_points_give_no_estimate():
    theta = 1.2
    ring = G.joint_circle_radius - G.ir_mount_distance * math.cos(theta)
    # D2 and D3 both on the x-axis line y = -sin30 * k and D1 on the same line is impossible;
    # instead put all three points on the line y = -ring/2 ... D1 at y = ring - md1
    md = np.array([ring + ring * 0.5, 0.0, 0.0])  # D1 at (0, -ring/2), D2, D3 at y = -ring/2
    est = locate_section(md / math.sin(theta), theta)
    assert not est.valid and "collinear" in est.reason


@pytest.mark.parametrize(
    "mdp, theta, match",
    [([0.01, 0.01], 1.0, "3 beam distances"), ([0.01, -0.01, 0.01], 1.0, ">= 0"),
     ([0.01, 0.01, 0.01], 0.0, "theta"), ([0.01, 0.01, 0.01], float("nan"), "theta"),
     (["a", 0.01, 0.01], 1.0, "numbers")],
)
def test_impossible_input_raises(mdp, theta, match):
    with pytest.raises(ValueError, match=match):
        locate_section(mdp, theta)
