"""``berry_env/Harvest-v0``: continuous picking of every ripe berry of a row section (paper Fig. 13).

The row holds 3-4 clusters (``configs/scenes/harvest.yaml``); every ripe berry
is a target, detected by the camera at the start.  The gripper starts below the
first; after each cut sequence the next target becomes current (whether the
cut succeeded or not).  Picked berries stay in the container until it is
emptied through the trapdoor over the punnet.  The episode ends (terminated)
once every target has been tried and the container has been emptied, or at the
time limit (truncated: 1800 steps, 90 s).

**Action** ``Box(-1, 1, (7,))``: the five Pick actions, then

5. travel: > 0.5 moves the mount at ``MountSpec.travel_speed`` (0.5 m/s) for this
   step instead of the search speed;
6. empty: > 0.5 runs, inside this step, the emptying sequence: move down and over
   the punnet at travel speed, open the trapdoor for 1 s, close it.

As in Pick, finite actions outside [-1, 1] are clipped to it, and an action that is
not 7 finite real numbers raises ValueError naming it without changing the episode.

**Observation** ``Box(float32, (15,))``: the 13 Pick values, relative to the current
target's detection (the punnet's drop point once all targets are done), then the
container's fill (berries / capacity) and the fraction of targets still to pick.

**info** adds ``berries_picked`` (targets cut), ``in_punnet`` (targets in the punnet),
``targets`` (how many), ``picking_time_s`` (the paper's "picking only" time: the
time spent on targets, without the emptying trips) and ``empty_time_s``.
``is_success``: every target in the punnet, nothing damaged, no unripe berry taken.
"""

from __future__ import annotations

from berry_env.envs.base import BerryEnv
from berry_env.tasks.harvest import HarvestTask


class HarvestEnv(BerryEnv):
    """Pick every ripe berry of a row section and empty the container into the punnet: the spaces
    are the module docstring's, the reward and success ``berry_env.tasks.harvest``'s."""

    task_class = HarvestTask
    default_scene = "harvest"
    obs_modes = ("default",)


__all__ = ["HarvestEnv"]
