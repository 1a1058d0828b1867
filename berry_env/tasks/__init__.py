"""Tasks: what an episode asks of the gripper, what counts as success, and how it is rewarded.

* ``berry_env.tasks.rules``: the damage rules and container bookkeeping every task uses;
* ``berry_env.tasks.sequences``: the device's cut and emptying sequences;
* ``berry_env.tasks.pick``: pick one target berry (``berry_env/Pick*-v0``);
* ``berry_env.tasks.harvest``: pick every ripe berry of a row and empty the container into the
  punnet (``berry_env/Harvest-v0``).

The time limits live here, the one home of each: the registered ``max_episode_steps`` and the
observation's elapsed-time value both come from them.
"""

from __future__ import annotations

from berry_env.sim.specs import SimSpec

PICK_TIME_LIMIT_S = 15.0
"""[s] sim time of a Pick episode: twice the paper's 7.49 s per berry."""

HARVEST_TIME_LIMIT_S = 90.0
"""[s] sim time of a Harvest episode (a row section of 3-4 clusters, ``configs/scenes/harvest.yaml``)."""


def episode_steps(time_limit_s: float, sim: SimSpec | None = None) -> int:
    """Env steps (control periods of ``sim``, 50 ms by default) in ``time_limit_s`` [s]."""
    period = (sim or SimSpec()).control_period
    steps = round(time_limit_s / period)
    if abs(steps * period - time_limit_s) > 1e-9:
        raise ValueError(f"time limit {time_limit_s!r} s is not a whole number of {period!r} s control periods")
    return steps


__all__ = ["HARVEST_TIME_LIMIT_S", "PICK_TIME_LIMIT_S", "episode_steps"]
