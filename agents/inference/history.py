"""A policy on a history of observations: the input of a ``berry distill`` student.

A student's input is its last ``history`` observations, oldest first, flat, the first observation
of an episode repeated before there are enough (Gymnasium's ``FrameStackObservation(env, history,
padding_type="reset")`` then ``FlattenObservation`` give the same vectors, for RL fine-tuning).
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np

from agents.inference.closing_head import SHUT_COMMAND, says_closing
from berry_env.tasks.base import SERVO_COMMAND


def stacked_space(space: gym.spaces.Box, history: int) -> gym.spaces.Box:
    """The student's input space: ``history`` copies of the env's observation box, flat."""
    return gym.spaces.Box(np.tile(space.low, history), np.tile(space.high, history), dtype=np.float32)


class HistoryPolicy:
    """A policy on the last ``history`` observations (oldest first, flat; the first observation of
    an episode repeated until there are enough): SB3's ``predict`` on single observations, the
    history cleared by ``reset()`` or ``episode_start``.  With a ``closing_head``
    (``agents.inference.closing_head``) the opening command is -1 wherever the head says closing."""

    def __init__(self, inner, history: int, closing_head=None) -> None:
        self.inner = inner
        self.history = int(history)
        self.closing_head = closing_head
        self._frames: deque = deque(maxlen=self.history)

    def reset(self, index: int = 0) -> None:
        self._frames.clear()

    def stack(self, observation) -> np.ndarray:
        """Take in one observation; the student's input now (float32, flat)."""
        obs = np.asarray(observation, dtype=np.float32).reshape(-1)
        if not self._frames:
            self._frames.extend([obs] * self.history)
        else:
            self._frames.append(obs)
        return np.concatenate(self._frames)

    def act(self, x: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The action for one student input ``x`` (a stacked history, :meth:`stack`)."""
        action, _ = self.inner.predict(x, deterministic=deterministic)
        if self.closing_head is not None and says_closing(self.closing_head, x):
            action = np.array(action, copy=True)
            action[SERVO_COMMAND] = SHUT_COMMAND
        return action

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        return self.act(self.stack(observation), deterministic=deterministic), state


__all__ = ["HistoryPolicy", "stacked_space"]
