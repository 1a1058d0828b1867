"""The paper's continuous picking (Fig. 13) as a policy for ``berry_env/Harvest-v0``.

For each detected ripe berry: move fast below it (down first, then across, at
travel speed), then run the paper's picking controller (``PaperController``:
open, slow search, swallow, PID, offset_z, cut).  When the container is full,
and after the last berry, empty it through the trapdoor over the punnet.
Default observations only; SB3's ``predict`` interface.
"""

from __future__ import annotations

import enum

import numpy as np

from baselines.paper_controller import ControllerConfig, PaperController
from berry_env import portable_math as pm
from berry_env.berry.shape import BerryShape
from berry_env.observation import DEFAULT_OBS_SIZE, HARVEST, decode_observation
from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry
from berry_env.sim.specs import MountSpec
from berry_env.units import mm

START_BELOW = mm(50.0)
"""[m] gap from the detected tip down to the closed finger tips before a pick starts (the middle
of the Pick envs' 40-60 mm)."""


class Stage(enum.IntEnum):
    DESCEND = 0
    TRAVEL = 1
    PICK = 2
    EMPTY = 3


class HarvestController:
    """Continuous picking of every target of a Harvest-v0 episode (single env)."""

    def __init__(self, config: ControllerConfig | None = None, geometry: GripperGeometry = DEFAULT_GEOMETRY,
                 ir_spec=None, calibration=None, capacity: int | None = None) -> None:
        self.picker = PaperController(config, geometry, ir_spec, calibration)
        self.geometry = geometry
        self.capacity = capacity
        self.travel_speed = MountSpec().travel_speed
        self.reset()

    def reset(self, index: int = 0) -> None:
        self.stage = Stage.DESCEND
        self.remaining = None
        self.picker.reset(0)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim != 1:
            raise ValueError("HarvestController drives one env: pass one observation of shape (15,)")
        if episode_start is not None and np.atleast_1d(episode_start)[0]:
            self.reset()
        fill, remaining = obs[HARVEST["container_fill"]][0], obs[HARVEST["targets_left"]][0]
        if self.remaining is not None and remaining < self.remaining:  # a cut ran: next target
            self.picker.reset(0)
            full = self.capacity is not None and fill * self.capacity >= self.capacity
            self.stage = Stage.EMPTY if (full or remaining <= 0) else Stage.DESCEND
        self.remaining = remaining
        action = np.full(7, -1.0, dtype=np.float32)
        if remaining <= 0 or self.stage == Stage.EMPTY:
            if fill > 0 or self.stage == Stage.EMPTY:
                action[6] = 1.0
                self.stage = Stage.DESCEND
            return action, state
        o = decode_observation(obs[:DEFAULT_OBS_SIZE], geometry=self.geometry)
        disp = o["displacement"]
        shape = BerryShape(float(np.clip(o["detected_diameter"], mm(10), mm(60))))
        start_dz = -(shape.length - shape.shoulder_depth) - START_BELOW - self.geometry.closed_tip_height
        if self.stage == Stage.DESCEND:
            err = np.array([0.0, 0.0, start_dz - disp[2]])
            if pm.hypot(float(disp[0]), float(disp[1])) < mm(5) or err[2] > -mm(3):
                self.stage = Stage.TRAVEL
            else:
                return self._travel(action, err), state
        if self.stage == Stage.TRAVEL:
            err = np.array([-disp[0], -disp[1], start_dz - disp[2]])
            if pm.norm(err) < mm(3) and pm.norm(o["mount_velocity"]) < 0.01:
                self.stage = Stage.PICK
            else:
                return self._travel(action, err), state
        pick, _ = self.picker.predict(obs[:DEFAULT_OBS_SIZE])
        action[:5] = pick
        return action, state

    def _travel(self, action: np.ndarray, err: np.ndarray) -> np.ndarray:
        v = np.clip(err * 4.0, -self.travel_speed, self.travel_speed)
        action[:3] = v / self.travel_speed
        action[3] = -1.0
        action[5] = 1.0
        return action
