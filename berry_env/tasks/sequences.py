"""The device's scripted sequences, each run inside one env step through ``BerryWorld``'s commands:
the cut sequence (close the fingers, cut, open the blades, let the berry drop into the container;
paper Sec. III) and the emptying sequence (over the punnet, trapdoor open, closed again).
"""

from __future__ import annotations

import math

import numpy as np

from berry_env import portable_math as pm
from berry_env.sim.world import PUNNET_CENTRE

FINGER_SETTLE_TIME = 0.1
"""[s] pause with the fingers closed before the cutter runs.  Ours."""

SETTLE_TIME = 0.6
"""[s] the cut sequence waits this long after the blades open for the berry to drop into the
container (a 150 mm fall takes 0.18 s; the rest lets it come to rest).  Ours."""

EMPTY_OPEN_TIME = 1.0
"""[s] the trapdoor stays open this long over the punnet.  Ours."""

EMPTY_CLEARANCE = 0.04
"""[m] height of the container's bottom over the punnet's rim while emptying.  Ours."""

EMPTY_GAIN = 4.0
"""[1/s] gain of the emptying trip's position loop (mount velocity per metre of error, limited to
``MountSpec.travel_speed``).  Ours."""


def run_cut_sequence(world) -> None:
    """Close the fingers, cut, open the blades, let the berry drop (whole control periods, the
    servo at its speed limit)."""
    g, dt = world.geometry, world.sim.control_period
    speed = world.servo_spec.max_speed
    world.command(np.zeros(3), 0.0)
    world.step(int(math.ceil(max(world.servo_angle, 0.0) / speed / dt)) + int(FINGER_SETTLE_TIME / dt))
    world.command(np.zeros(3), g.min_servo_angle)
    world.step(int(math.ceil((world.servo_angle - g.min_servo_angle) / speed / dt)))
    world.cut()
    world.command(np.zeros(3), 0.0)
    world.step(int(math.ceil(-g.min_servo_angle / speed / dt)))
    world.step(int(SETTLE_TIME / dt))


def drop_point(world) -> np.ndarray:
    """[m] the gripper origin's position for emptying the container over the punnet."""
    return np.array([PUNNET_CENTRE[0], PUNNET_CENTRE[1],
                     PUNNET_CENTRE[2] + 0.05 + EMPTY_CLEARANCE + world.geometry.container_height])


def run_empty_sequence(world) -> None:
    """Down and over the punnet at travel speed, trapdoor open for ``EMPTY_OPEN_TIME``, closed again."""
    target = drop_point(world)
    travel = world.mount_spec.travel_speed
    for stage in ("down", "over"):
        for _ in range(400):
            pos = world.mount_position()
            goal = np.array([pos[0], pos[1], target[2]]) if stage == "down" else target
            err = goal - pos
            if pm.norm(err) < 0.003 and pm.norm(world.mount_velocity) < 0.02:
                break
            world.command(np.clip(err * EMPTY_GAIN, -travel, travel), 0.0)
            world.step(1)
    world.command(np.zeros(3), 0.0)
    world.set_trapdoor(True)
    world.step(int(round(EMPTY_OPEN_TIME / world.sim.control_period)))
    world.set_trapdoor(False)
    world.step(6)


__all__ = ["EMPTY_CLEARANCE", "EMPTY_OPEN_TIME", "FINGER_SETTLE_TIME", "SETTLE_TIME", "drop_point",
           "run_cut_sequence", "run_empty_sequence"]
