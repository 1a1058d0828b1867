"""The Vishay TCRT5000 reflective IR sensor, its sunlight filter and its calibration.

Paper, Sec. IV-A and Fig. 5: each reading is taken twice, LED on for 0.5 ms
(reflected signal + ambient light) and LED off for 0.5 ms (ambient only); the
difference is the filtered reading, which stays stable under changing sunlight
(Fig. 5a).  A calibration with a strawberry as the obstacle turns the filtered
analog value back into a distance (Fig. 5b).

The model, step by step (all constants in ``IRSensorSpec``):

1. optical response: the phototransistor current relative to its peak,
   ``relative_response(d)``, shaped like the datasheet's "relative collector
   current vs. distance" curve: 0 at contact, a maximum of 1 at 2.5 mm, a
   power-law fall beyond it;
2. reflected signal [ADC counts] = ``signal_at_peak`` x reflectance of what the
   beam hits (berry = 1, the calibration target) x relative response;
3. ambient light [counts] adds to every read, LED on or off; it changes over
   time (``AmbientLight``);
4. each read gets Gaussian read noise, then the ADC clips to [0, full scale]
   and quantises to integer counts;
5. filtered reading = read(LED on) - read(LED off); unfiltered = read(LED on).

Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env import portable_math as pm
from berry_env.units import mm, to_mm

REFLECTANCE = {
    "berry": 1.0,
    "leaf": 0.85,
    "stem": 0.7,
    "finger": 1.4,
}
"""Near-infrared (950 nm) reflectance relative to a ripe strawberry, the
calibration target.  Ours, from the general shape of published NIR spectra:
fruit skin and leaves both reflect about 40-60 % at 950 nm (leaf slightly
less, a thin stem less again because it fills little of the beam); the fingers
are white PLA, which reflects more.  Changing these changes how far an object
seems, which is the physical effect the calibration cannot remove."""


@dataclass(frozen=True)
class IRSensorSpec:
    """Constants of one TCRT5000 channel read by a 10-bit ADC (SI units, counts)."""

    peak_distance: float = mm(2.5)
    """[m] distance of maximum response.  TCRT5000 datasheet: peak operating
    distance 2.5 mm (relative collector current vs. distance curve)."""

    falloff_exponent: float = 3.5
    """[-] exponent m of the model curve x^2 (1+k) / (1 + k x^m), x = d / d_peak,
    k = 2 / (m - 2), which peaks at x = 1.  Ours: m = 3.5 puts the response at
    about 0.45 at 6 mm and 0.2 at 10 mm, as on the datasheet's curve."""

    signal_at_peak: float = 900.0
    """[counts] filtered reading of the berry target at the peak distance.  Ours:
    the gain resistor chosen so the closest reading stays below full scale with
    indoor light."""

    adc_full_scale: int = 1023
    """[counts] 10-bit ADC (an Arduino-class microcontroller; the paper does not
    name it)."""

    read_noise: float = 1.5
    """[counts] standard deviation of the noise of one read.  Ours; the
    paper's diameter error (0.81 +/- 0.93 mm) is the measurement that calibrates
    it (see ``berry paper``)."""

    full_sun_ambient: float = 600.0
    """[counts] ambient contribution of full direct sunlight with the LED off.
    Ours: enough to move an unfiltered reading by tens of mm, as in Fig. 5a,
    while leaving the filtered one inside the ADC's range."""

    min_range: float = mm(3.0)
    """[m] closest distance of the calibrated (monotone, falling) branch: just
    past the peak, where the reading is one-to-one with distance."""

    max_range: float = mm(40.0)
    """[m] farthest calibrated distance: the largest opening radius, beyond which
    the beam leaves the gripper.  The gripper uses 3-40 mm."""

    led_period: float = 0.5e-3
    """[s] LED-on and LED-off read windows.  Paper, Sec. IV-A: 0.5 ms each."""

    sample_period: float = 0.050
    """[s] time between two filtered readings.  Paper, Sec. IV-A: every 50 ms."""

    def __post_init__(self) -> None:
        for name in ("peak_distance", "signal_at_peak", "min_range", "max_range", "led_period", "sample_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"IRSensorSpec.{name} must be a finite number > 0, got {value!r}")
        if not self.falloff_exponent > 2.0:
            raise ValueError(f"IRSensorSpec.falloff_exponent must be > 2 for a peaked curve, got {self.falloff_exponent!r}")
        if not self.read_noise >= 0:
            raise ValueError(f"IRSensorSpec.read_noise must be >= 0, got {self.read_noise!r}")
        if not self.full_sun_ambient >= 0:
            raise ValueError(f"IRSensorSpec.full_sun_ambient must be >= 0, got {self.full_sun_ambient!r}")
        if not (self.peak_distance < self.min_range < self.max_range):
            raise ValueError(
                "IRSensorSpec needs peak_distance < min_range < max_range, got "
                f"{to_mm(self.peak_distance)} mm, {to_mm(self.min_range)} mm, {to_mm(self.max_range)} mm"
            )
        if int(self.adc_full_scale) != self.adc_full_scale or self.adc_full_scale < 1:
            raise ValueError(f"IRSensorSpec.adc_full_scale must be a positive integer, got {self.adc_full_scale!r}")


DEFAULT_IR_SPEC = IRSensorSpec()


def relative_response(distance, spec: IRSensorSpec = DEFAULT_IR_SPEC):
    """Phototransistor current relative to its maximum [-] at beam distance ``distance`` [m].

    0 at contact, 1 at ``spec.peak_distance``, falling as x^(2-m) far away;
    0 for an infinite distance (the beam hits nothing).
    """
    d = np.asarray(distance, dtype=float)
    if not (d >= 0.0).all():  # NaN fails this too
        raise ValueError(f"IR beam distance must be >= 0 m (inf = nothing hit), got {distance!r}")
    if (d == np.inf).all():  # no beam hits anything (most IR samples): no signal
        return 0.0 if np.ndim(distance) == 0 else np.zeros(d.shape)
    m = spec.falloff_exponent
    k = 2.0 / (m - 2.0)
    x = np.where(d == np.inf, 0.0, d) / spec.peak_distance  # x = 0 gives 0: nothing hit, no signal
    out = x**2 * (1.0 + k) / (1.0 + k * pm.power(x, m))
    return float(out) if np.ndim(distance) == 0 else out


def reflected_signal(distance, reflectance=1.0, spec: IRSensorSpec = DEFAULT_IR_SPEC):
    """Noise-free LED signal [counts] from a surface of relative ``reflectance`` at ``distance`` [m]."""
    return spec.signal_at_peak * np.asarray(reflectance, dtype=float) * relative_response(distance, spec)


def _adc(value: np.ndarray, spec: IRSensorSpec) -> np.ndarray:
    """[counts] the ADC's reading of ``value``: rounded and held to 0..full scale."""
    return np.minimum(np.maximum(0.0, np.rint(value)), spec.adc_full_scale)  # as np.clip, -0.0 kept


def read_counts(
    distance,
    reflectance,
    ambient_on,
    ambient_off,
    rng: np.random.Generator,
    led_filter: bool = True,
    spec: IRSensorSpec = DEFAULT_IR_SPEC,
) -> np.ndarray:
    """One reading [counts] of each sensor, with or without the LED on/off filter.

    ``distance`` [m] and ``reflectance`` [-] describe what each beam hits;
    ``ambient_on`` and ``ambient_off`` [counts] are the ambient light during the
    LED-on and LED-off windows (0.5 ms apart).  With ``led_filter`` the result
    is read(on) - read(off), else read(on).  Returns float counts (integers
    after quantisation; the filtered value may be negative by noise).
    """
    signal = np.asarray(reflected_signal(distance, reflectance, spec), dtype=float)
    shape = signal.shape
    on = _adc(signal + ambient_on + rng.normal(0.0, spec.read_noise, shape), spec)
    if not led_filter:
        return on
    off = _adc(ambient_off + rng.normal(0.0, spec.read_noise, shape), spec)
    return on - off


@dataclass
class AmbientLight:
    """Sunlight reaching the sensors [counts with LED off], changing over time.

    ``level`` in [0, 1] is the fraction of full sun; it follows an
    Ornstein-Uhlenbeck process around ``mean_level`` (clouds and leaf shade)
    with standard deviation ``level_std`` and correlation time ``time_constant``
    [s], clipped to [0, 1].  Ours: the paper only shows that sunlight changes
    (Fig. 5a).  All randomness comes from the generator passed to ``reset`` and
    ``advance``.
    """

    mean_level: float = 0.3
    level_std: float = 0.15
    time_constant: float = 2.0
    spec: IRSensorSpec = DEFAULT_IR_SPEC
    level: float = 0.3

    def __post_init__(self) -> None:
        if not 0.0 <= self.mean_level <= 1.0:
            raise ValueError(f"AmbientLight.mean_level must be in [0, 1], got {self.mean_level!r}")
        if not self.level_std >= 0.0:
            raise ValueError(f"AmbientLight.level_std must be >= 0, got {self.level_std!r}")
        if not self.time_constant > 0.0:
            raise ValueError(f"AmbientLight.time_constant must be > 0 s, got {self.time_constant!r}")

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the level at the start of an episode from the stationary distribution."""
        self.level = float(np.clip(self.mean_level + self.level_std * rng.normal(), 0.0, 1.0))

    def advance(self, dt: float, rng: np.random.Generator) -> float:
        """Move the level on by ``dt`` [s] (exact OU update) and return the ambient [counts]."""
        if dt < 0:
            raise ValueError(f"AmbientLight.advance needs dt >= 0 s, got {dt!r}")
        decay = math.exp(-dt / self.time_constant)
        noise = self.level_std * math.sqrt(max(0.0, 1.0 - decay**2)) * rng.normal()
        self.level = min(max(self.mean_level + (self.level - self.mean_level) * decay + noise, 0.0), 1.0)
        return self.counts

    @property
    def counts(self) -> float:
        """Ambient light now [counts]."""
        return self.level * self.spec.full_sun_ambient


DEVICE_CALIBRATION_SEED = 20180521
"""Seed of the one simulated calibration run of the device (Fig. 5b), ``IRCalibration.device``.
The calibration is a fixed property of the gripper, made once, not an episode's randomness
(that comes from the env's ``np_random``)."""


@dataclass(frozen=True)
class IRCalibration:
    """Filtered reading [counts] -> beam distance [m], from a calibration table (Fig. 5b).

    The table holds the mean filtered reading at known distances on the
    monotone (falling) branch.  ``distance`` interpolates it linearly in
    log(reading); a reading below the table's smallest (the farthest
    calibrated distance) means the beam sees nothing and returns ``inf``; a
    reading above the largest returns the closest calibrated distance (the
    sensor cannot tell nearer from there: its curve turns over at 2.5 mm).
    """

    distances: tuple[float, ...]
    readings: tuple[float, ...]

    def __post_init__(self) -> None:
        d = np.asarray(self.distances, dtype=float)
        v = np.asarray(self.readings, dtype=float)
        if d.ndim != 1 or d.shape != v.shape or d.size < 2:
            raise ValueError(f"IRCalibration needs two equal 1-D tables of >= 2 points, got {d.shape} and {v.shape}")
        if np.any(np.diff(d) <= 0):
            raise ValueError("IRCalibration.distances must increase strictly")
        if np.any(v <= 0) or np.any(np.diff(v) >= 0):
            raise ValueError(
                "IRCalibration.readings must be > 0 and fall strictly with distance "
                f"(the calibrated branch is past the peak), got {v.tolist()}"
            )

    @classmethod
    def ideal(cls, spec: IRSensorSpec = DEFAULT_IR_SPEC, points: int = 60) -> IRCalibration:
        """The noise-free calibration of the model itself, on a berry target."""
        d = pm.geomspace(spec.min_range, spec.max_range, points)
        return cls(tuple(d.tolist()), tuple(np.asarray(reflected_signal(d, 1.0, spec)).tolist()))

    @classmethod
    def device(cls, spec: IRSensorSpec = DEFAULT_IR_SPEC) -> IRCalibration:
        """The gripper's own calibration: ``measure`` run once with the generator seeded by
        ``DEVICE_CALIBRATION_SEED``, the same table in every env and controller."""
        return cls.measure(np.random.default_rng(DEVICE_CALIBRATION_SEED), spec)

    @classmethod
    def measure(
        cls,
        rng: np.random.Generator,
        spec: IRSensorSpec = DEFAULT_IR_SPEC,
        points: int = 30,
        samples_per_point: int = 20,
        ambient: float = 0.0,
    ) -> IRCalibration:
        """Simulate the paper's calibration test: a berry held at known distances, filtered
        readings averaged at each (Fig. 5b), and the table built from the means."""
        d = pm.geomspace(spec.min_range, spec.max_range, points)
        means = np.empty_like(d)
        for i, di in enumerate(d):
            samples = read_counts(np.full(samples_per_point, di), 1.0, ambient, ambient, rng, True, spec)
            means[i] = samples.mean()
        # Averaged noisy counts can tie or invert at the far end; keep the strictly
        # falling part, which is what a person fitting Fig. 5b would keep.
        keep = [0]
        for i in range(1, len(d)):
            if means[i] < means[keep[-1]] and means[i] > 0:
                keep.append(i)
        return cls(tuple(d[keep].tolist()), tuple(means[keep].tolist()))

    @property
    def min_reading(self) -> float:
        """[counts] smallest reading that still counts as a detection."""
        return float(self.readings[-1])

    def distance(self, reading):
        """Beam distance [m] for a filtered reading [counts]; inf where nothing is seen."""
        v = np.asarray(reading, dtype=float)
        if np.any(np.isnan(v)):
            raise ValueError(f"IR reading must not be NaN, got {reading!r}")
        table_v = pm.log(np.asarray(self.readings)[::-1])
        table_d = np.asarray(self.distances)[::-1]
        logv = pm.log(np.maximum(v, 1e-300))
        out = np.interp(logv, table_v, table_d)
        out = np.where(v < self.min_reading, np.inf, out)
        return float(out) if np.ndim(reading) == 0 else out
