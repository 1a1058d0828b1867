"""One episode's data, recorded as the evaluator runs it: the env's observations (the reset's and
every step's), the actions it was given, rewards, terminations and truncations, and beside them
the privileged state at each of those observations and, for the oracle, its closing decision at
each step.

The episode is run by the evaluator's own runner (``agents.evaluation.episodes.run_episode``) on
the env wrapped in :class:`EpisodeRecorder`, which passes every ``reset`` and ``step`` through
unchanged and keeps what they return; so the episode, and its ``episode_hash``, are the ones
``berry eval`` runs for that seed.  The privileged state is computed from the same env instance
after each reset and step, as the env's ``obs_mode="privileged"`` observation would be there
(:func:`privileged_state`); computing it draws no random number and changes nothing in the env.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from agents.evaluation.episodes import EvaluationJob, run_chunk
from berry_env.envs.base import OBSERVATION_MODES, TASK_PART

PRIVILEGED_MODE = "privileged"
"""The observation mode whose vector :func:`privileged_state` computes."""


def has_privileged_mode(env) -> bool:
    """Whether ``env``'s class has the privileged observation mode (the Pick envs; not ``Harvest-v0``)."""
    return PRIVILEGED_MODE in getattr(env.unwrapped, "obs_modes", ())


def privileged_state(env) -> np.ndarray | None:
    """The observation that ``env`` (a berry_env env, wrapped or not) would give now with
    ``obs_mode="privileged"``: the parts that mode lists in ``OBSERVATION_MODES`` (the device's
    13-value state, then the simulator's 20 privileged values), with the task's extra values where
    the task has them, as one float32 vector.  None for an env whose class has no privileged mode
    (``Harvest-v0``)."""
    if not has_privileged_mode(env):
        return None
    base = env.unwrapped
    parts = OBSERVATION_MODES[PRIVILEGED_MODE]
    if base.task.extra_layout is not None:
        parts += (TASK_PART,)
    return np.concatenate([part.value(base) for part in parts]).astype(np.float32)


def _stacked(observations: list):
    """A list of observations (arrays, or dicts of arrays) as one array (or a dict of arrays) with
    the step as the first axis."""
    if isinstance(observations[0], dict):
        return {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    return np.stack(observations)


class EpisodeRecorder(gym.Wrapper):
    """``env`` with a memory of the episode under way: every ``reset`` and ``step`` is passed
    through unchanged, and their observations, the actions, rewards and flags are kept, with the
    privileged state at each observation and, where a policy is watched (:meth:`watch`) and has
    ``closing()``, its value at each step.  The actions are kept as the env acts on them: the
    policy's action as float64, clipped to the action box."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._closing = None
        self._clear()

    def watch(self, policy) -> None:
        """Record ``policy.closing()`` (the oracle's closing decision, as of its last ``predict``)
        before each step, where ``policy`` has it."""
        closing = getattr(policy, "closing", None)
        self._closing = closing if callable(closing) else None

    def _clear(self) -> None:
        self._observations, self._privileged, self._actions = [], [], []
        self._rewards, self._terminations, self._truncations, self._closings = [], [], [], []

    def _keep(self, obs) -> None:
        self._observations.append({k: np.array(v) for k, v in obs.items()} if isinstance(obs, dict) else np.array(obs))
        self._privileged.append(privileged_state(self.env))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._clear()
        self._keep(obs)
        return obs, info

    def step(self, action):
        if self._closing is not None:
            self._closings.append(bool(self._closing()))
        box = self.env.action_space
        self._actions.append(np.clip(np.asarray(action, dtype=np.float64), box.low, box.high))
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._keep(obs)
        self._rewards.append(float(reward))
        self._terminations.append(bool(terminated))
        self._truncations.append(bool(truncated))
        return obs, reward, terminated, truncated, info

    def result(self, record: dict) -> dict:
        """The episode just run (:meth:`episode`) with its ``seed`` and ``record`` (the evaluator's
        record of it: outcome, ``steps``, ``episode_hash``)."""
        return {**self.episode(), "seed": record["seed"], "record": record}

    def episode(self) -> dict:
        """The episode recorded since the last reset: ``observations`` (N + 1, the reset's first),
        ``actions`` (N, float64), ``rewards`` (N, float64), ``terminations`` and ``truncations`` (N,
        bool) and ``infos``: ``privileged`` (N + 1 x 33 float32, at each observation; left out
        where the env has no privileged mode) and ``teacher_closing`` (N bool, the watched
        policy's ``closing()`` before each step; only where it has one)."""
        infos = {}
        if self._privileged and self._privileged[0] is not None:
            infos["privileged"] = np.stack(self._privileged)
        if self._closing is not None:
            infos["teacher_closing"] = np.array(self._closings, dtype=bool)
        return {
            "observations": _stacked(self._observations),
            "actions": np.stack(self._actions),
            "rewards": np.array(self._rewards, dtype=np.float64),
            "terminations": np.array(self._terminations, dtype=bool),
            "truncations": np.array(self._truncations, dtype=bool),
            "infos": infos,
        }


def record_chunk(job: EvaluationJob, on_episode=None) -> list[dict]:
    """The episodes of ``job``'s seeds, in seed order, each as :meth:`EpisodeRecorder.result` gives
    it, run by the evaluator's ``run_chunk`` on the env in an :class:`EpisodeRecorder`;
    ``on_episode(1)`` after each episode (a progress bar).  Defined at the top level so that
    worker processes can run it."""
    return run_chunk(job, on_episode, EpisodeRecorder)


__all__ = ["PRIVILEGED_MODE", "EpisodeRecorder", "has_privileged_mode", "privileged_state", "record_chunk"]
