"""The TCRT5000 model: its curve, the sunlight filter, quantisation and calibration (paper Fig. 5)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from berry_env.perception import (
    DEFAULT_IR_SPEC as SPEC,
    AmbientLight,
    IRCalibration,
    IRSensorSpec,
    read_counts,
    relative_response,
)
from berry_env.units import mm


def test_curve_peaks_at_the_datasheet_distance():
    d = np.linspace(mm(0.05), mm(40), 20000)
    r = relative_response(d)
    assert d[np.argmax(r)] == pytest.approx(mm(2.5), abs=mm(0.01))
    assert r.max() == pytest.approx(1.0, abs=1e-6)
    assert relative_response(0.0) == 0.0 and relative_response(np.inf) == 0.0
    # monotone falling over the range the gripper uses
    used = relative_response(np.linspace(SPEC.min_range, SPEC.max_range, 500))
    assert np.all(np.diff(used) < 0)


def test_reflectance_scales_the_reading():
    rng = np.random.default_rng(0)
    spec = IRSensorSpec(read_noise=0.0)
    berry = read_counts(mm(8), 1.0, 0.0, 0.0, rng, spec=spec)
    leaf = read_counts(mm(8), 0.5, 0.0, 0.0, rng, spec=spec)
    assert leaf == pytest.approx(berry * 0.5, abs=1.0)


def test_quantised_and_clipped_to_the_adc():
    rng = np.random.default_rng(1)
    out = read_counts(np.full(100, mm(5)), 1.0, 2000.0, 2000.0, rng, led_filter=False)
    assert np.all(out == SPEC.adc_full_scale)
    out = read_counts(np.full(100, mm(5)), 1.0, 0.0, 0.0, rng)
    assert np.all(out == np.rint(out))


def _run_sunlight(led_filter, seed=3, seconds=20.0):
    rng = np.random.default_rng(seed)
    sun = AmbientLight(mean_level=0.4, level_std=0.25, time_constant=1.5)
    sun.reset(rng)
    readings = []
    for _ in range(int(seconds / SPEC.sample_period)):
        on = sun.advance(SPEC.sample_period, rng)
        off = sun.advance(SPEC.led_period, rng)
        readings.append(read_counts(mm(10), 1.0, on, off, rng, led_filter=led_filter))
    return np.array(readings)


def test_filter_removes_changing_sunlight():
    filtered = _run_sunlight(True)
    raw = _run_sunlight(False)
    truth = float(np.rint(SPEC.signal_at_peak * relative_response(mm(10))))
    assert abs(filtered.mean() - truth) < 2.0
    assert filtered.std() < 3 * SPEC.read_noise
    # without the filter sunlight adds hundreds of counts and swings with the clouds
    assert raw.mean() - truth > 100
    assert raw.std() > 20 * filtered.std()


def test_calibration_distance_error_with_and_without_filter():
    rng = np.random.default_rng(7)
    cal = IRCalibration.measure(rng)
    d_true = mm(12)
    filt = cal.distance(read_counts(np.full(400, d_true), 1.0, 300.0, 300.0, rng, led_filter=True))
    assert np.median(np.abs(filt - d_true)) < mm(0.5)
    unfilt = cal.distance(read_counts(np.full(400, d_true), 1.0, 300.0, 300.0, rng, led_filter=False))
    # sunlight read as signal makes the berry look much closer
    assert np.median(unfilt) < d_true - mm(5)


@settings(max_examples=60, deadline=None)
@given(st.floats(min_value=float(SPEC.min_range), max_value=float(SPEC.max_range)))
def test_ideal_calibration_inverts_the_curve(d):
    cal = IRCalibration.ideal()
    reading = SPEC.signal_at_peak * relative_response(d)
    assert cal.distance(reading) == pytest.approx(d, rel=2e-3)


def test_nothing_seen_reads_infinite():
    cal = IRCalibration.ideal()
    rng = np.random.default_rng(0)
    reading = read_counts(np.inf, 1.0, 100.0, 100.0, rng)
    assert cal.distance(float(reading)) == np.inf
    assert cal.distance(0.0) == np.inf


def test_same_generator_same_readings():
    a = read_counts(np.full(5, mm(9)), 1.0, 50, 50, np.random.default_rng(42))
    b = read_counts(np.full(5, mm(9)), 1.0, 50, 50, np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"peak_distance": -1.0}, "peak_distance"), ({"falloff_exponent": 1.5}, "falloff_exponent"),
     ({"min_range": mm(1)}, "min_range"), ({"read_noise": -1}, "read_noise")],
)
def test_bad_spec_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        IRSensorSpec(**kwargs)


def test_bad_distances_and_ambient_are_rejected():
    with pytest.raises(ValueError, match="distance"):
        relative_response(-0.001)
    with pytest.raises(ValueError, match="mean_level"):
        AmbientLight(mean_level=1.5)
    with pytest.raises(ValueError, match="increase"):
        IRCalibration((0.01, 0.005), (10.0, 20.0))
