"""berry_env: Gymnasium environments of the cable-driven strawberry gripper of
Xiong, From & Isler (ICRA 2018), on PyBullet.

Importing the package registers the environment ids in ``ENV_IDS``::

    import gymnasium as gym
    import berry_env
    env = gym.make("berry_env/PickDense-v0")
"""

from __future__ import annotations

import gymnasium as gym

__version__ = "0.1.0"

from berry_env.tasks import HARVEST_TIME_LIMIT_S, PICK_TIME_LIMIT_S, episode_steps

MAX_EPISODE_STEPS = episode_steps(PICK_TIME_LIMIT_S)
"""Env steps of 50 ms in a Pick episode (300: ``berry_env.tasks.PICK_TIME_LIMIT_S``, 15 s)."""

_PICK_SCENES = {
    "PickIsolated": "pick_isolated",
    "PickCluster": "pick_cluster",
    "PickDense": "pick_dense",
}

PICK_ENV_IDS: tuple[str, ...] = tuple(f"berry_env/{name}-v0" for name in _PICK_SCENES)
HARVEST_ENV_ID = "berry_env/Harvest-v0"
HARVEST_MAX_EPISODE_STEPS = episode_steps(HARVEST_TIME_LIMIT_S)
"""Env steps of 50 ms in a Harvest episode (1800: ``berry_env.tasks.HARVEST_TIME_LIMIT_S``, 90 s)."""

ENV_IDS: tuple[str, ...] = (*PICK_ENV_IDS, HARVEST_ENV_ID)

for _name, _scene in _PICK_SCENES.items():
    _id = f"berry_env/{_name}-v0"
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="berry_env.envs.pick_env:BerryPickEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"scene": _scene},
        )

if HARVEST_ENV_ID not in gym.registry:
    gym.register(
        id=HARVEST_ENV_ID,
        entry_point="berry_env.envs.harvest_env:HarvestEnv",
        max_episode_steps=HARVEST_MAX_EPISODE_STEPS,
        kwargs={"scene": "harvest"},
    )

__all__ = ["ENV_IDS", "HARVEST_ENV_ID", "HARVEST_MAX_EPISODE_STEPS", "MAX_EPISODE_STEPS", "PICK_ENV_IDS", "__version__"]
