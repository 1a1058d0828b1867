"""A scripted policy that reads privileged simulator state: an upper reference, not a baseline.

``OraclePolicy`` knows the true calyx position of the target (which no sensor on
the device gives), opens the fingers to the true shoulder diameter plus a margin,
moves so the cutting position is ``stem_length`` above the calyx, and cuts once
there.  It shows what the mechanism can do when perception is perfect; the
paper's controller, which uses only the device's sensors, is in ``baselines/``.
It follows SB3's ``predict`` interface.
"""

from __future__ import annotations

import numpy as np

from berry_env.gripper.kinematics import servo_angle_for_opening
from berry_env.units import mm

_GAIN = 200.0  # [1/s] position error -> velocity, in units of the action scale
_TOLERANCE = mm(1.5)  # [m] the paper's alignment threshold, used here in 3-D


class OraclePolicy:
    """Scripted picking with privileged state; ``env`` is the (wrapped) env it acts in."""

    def __init__(self, env, stem_length: float = mm(10.0), margin: float = mm(8.0)) -> None:
        self.env = env
        self.stem_length = stem_length
        self.margin = margin

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        w = self.env.unwrapped.world
        g = w.geometry
        spec = w.berries[0].spec
        opening = min(spec.shoulder_diameter / 2.0 + self.margin, g.max_opening_radius)
        servo = servo_angle_for_opening(opening, g) / g.max_servo_angle * 2.0 - 1.0
        calyx, _ = w.fruit_pose(0)
        want = calyx + np.array([0.0, 0.0, self.stem_length - g.cut_height])
        err = want - w.mount_position()
        scale = w.mount_spec.search_speed
        action = np.zeros(5, dtype=np.float32)
        action[:3] = np.clip(err * _GAIN * 0.1 / scale, -1.0, 1.0)
        action[3] = servo
        settled = np.linalg.norm(w.gripper.velocity) < 0.01
        action[4] = 1.0 if (np.linalg.norm(err) < _TOLERANCE and settled) else -1.0
        return action, state
