"""The registered environments."""

from berry_env.envs.pick_env import BerryPickEnv

__all__ = ["BerryPickEnv"]
