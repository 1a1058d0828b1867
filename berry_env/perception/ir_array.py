"""The gripper's three IR sensors as one instrument: the beams the world casts, the sunlight
they read against, the TCRT5000 read chain and the device's calibration (paper Sec. IV-A).

Each 50 ms sample: the world casts the three beams (``BerryWorld.ir_beams``: distance from each
sensor face [m] and what each hits), the sunlight moves on by the sample period less the LED-off
read, then by the LED-off read, and ``read_counts`` gives the filtered (or, without the filter,
the LED-on) counts.  The configuration (``configs/sensors.yaml``) sets the spec, the filter and
the calibration ("measured": ``IRCalibration.device``; "ideal": the model's own noise-free table).
"""

from __future__ import annotations

import numpy as np

from berry_env.config import CALIBRATIONS
from berry_env.perception.ir_sensor import REFLECTANCE, AmbientLight, IRCalibration, IRSensorSpec, read_counts

HIT_REFLECTANCE = {
    "finger": REFLECTANCE["finger"],
    "berry": REFLECTANCE["berry"],
    "leaf": REFLECTANCE["leaf"],
    "other": REFLECTANCE["leaf"] * 0.5,
    "none": 0.0,
}
"""[-] reflectance of what a beam hits, by ``BerryWorld.ir_beams``'s kind (gutter and ground,
"other", lie far outside the sensor's range anyway)."""


class IRSensorArray:
    """The three IR sensors of the gripper, with their sunlight and calibration."""

    def __init__(self, spec: IRSensorSpec, led_filter: bool, calibration: str) -> None:
        if calibration not in CALIBRATIONS:
            raise ValueError(f"calibration={calibration!r} is not one of {list(CALIBRATIONS)}")
        self.spec = spec
        self.led_filter = bool(led_filter)
        self.calibration = IRCalibration.ideal(spec) if calibration == "ideal" else IRCalibration.device(spec)
        self.ambient: AmbientLight | None = None

    def reset(self, scene, rng: np.random.Generator) -> None:
        """Start an episode's sunlight (the scene's ``sunlight_*``), drawing its level from ``rng``."""
        self.ambient = AmbientLight(mean_level=scene.sunlight_mean, level_std=scene.sunlight_std,
                                    time_constant=scene.sunlight_time_constant, spec=self.spec)
        self.ambient.reset(rng)

    def sample(self, world, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One 50 ms sample: (counts of sensors 1-3, true beam distances [m] (inf: nothing within
        the beam's length), reflectance of what each beam hits)."""
        if self.ambient is None:
            raise RuntimeError("IRSensorArray.sample before reset()")
        distances, kinds = world.ir_beams()
        refl = np.array([HIT_REFLECTANCE[k] for k in kinds])
        on = self.ambient.advance(self.spec.sample_period - self.spec.led_period, rng)
        off = self.ambient.advance(self.spec.led_period, rng)
        counts = read_counts(distances, refl, on, off, rng, self.led_filter, self.spec)
        return counts, distances, refl


__all__ = ["HIT_REFLECTANCE", "IRSensorArray"]
