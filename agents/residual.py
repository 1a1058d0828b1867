"""Residual policies on top of the paper's controller.

The learned policy does not replace the paper's controller; it corrects it.
At each step the controller (``PaperController``, default observations only)
proposes an action; the agent sees the observation, the controller's phase and
its proposed action, and outputs a correction for the mount's motion
(actions 0-2), scaled by ``scale``.  The opening (action 3) and the cut
decision (action 4) stay the controller's.  This is what "trained for the
alignment and swallowing phase" means here: the agent can move the gripper
differently while the controller searches, aligns and swallows.

``ResidualWrapper`` is the env the agent trains in; ``ResidualAgent`` runs a
trained model the same way for evaluation (same observation, same combination).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from baselines.paper_controller import PaperController, Phase

N_PHASES = len(Phase)
PICK_ACTION_SIZE = 5
RESIDUAL_DIMS = 3  # motion x, y, z; never the opening or the cut


def _controller_for(env) -> PaperController:
    inner = env.unwrapped
    return PaperController(geometry=inner.geometry, ir_spec=inner.ir_spec, calibration=inner.ir_sensors.calibration)


def augment(obs: np.ndarray, phase: Phase, base_action: np.ndarray) -> np.ndarray:
    """The agent's observation: the env's, the controller's phase (one-hot) and its proposed action."""
    one_hot = np.zeros(N_PHASES, dtype=np.float32)
    one_hot[int(phase)] = 1.0
    return np.concatenate([np.asarray(obs, dtype=np.float32), one_hot, np.asarray(base_action, dtype=np.float32)])


def combine(base_action: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The action sent to the env: the controller's plus the scaled correction on dims 0-2, clipped."""
    out = np.array(base_action, dtype=np.float32)
    out[:RESIDUAL_DIMS] = np.clip(out[:RESIDUAL_DIMS] + scale * np.asarray(residual, dtype=np.float32)[:RESIDUAL_DIMS],
                                  -1.0, 1.0)
    return out


class ResidualWrapper(gym.Wrapper):
    """A Pick env seen through the paper's controller: actions are corrections to its actions."""

    def __init__(self, env: gym.Env, scale: float = 0.5) -> None:
        super().__init__(env)
        if env.action_space.shape != (PICK_ACTION_SIZE,):
            raise ValueError(f"ResidualWrapper needs a Pick env (5 actions), got action space {env.action_space}")
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"residual scale must be a finite number > 0, got {scale!r}")
        self.scale = float(scale)
        self.controller = _controller_for(env)
        base = env.observation_space
        self.observation_space = spaces.Box(
            np.concatenate([base.low, np.zeros(N_PHASES), -np.ones(PICK_ACTION_SIZE)]).astype(np.float32),
            np.concatenate([base.high, np.ones(N_PHASES), np.ones(PICK_ACTION_SIZE)]).astype(np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(RESIDUAL_DIMS,), dtype=np.float32)
        self._base_action = None

    def _propose(self, obs):
        self._base_action, _ = self.controller.predict(obs)
        return augment(obs, self.controller.phase(), self._base_action)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.controller.reset(0)
        return self._propose(obs), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (RESIDUAL_DIMS,) or not np.all(np.isfinite(a)):
            raise ValueError(f"residual action must be {RESIDUAL_DIMS} finite numbers, got {action!r}")
        obs, reward, term, trunc, info = self.env.step(combine(self._base_action, a, self.scale))
        return self._propose(obs), reward, term, trunc, info


class ResidualAgent:
    """A trained residual model and the paper's controller, with SB3's ``predict`` (single env).

    An SB3 model computes its corrections through ``agents.portable_policy.inference_policy`` with
    ``backend`` (None: ``$BERRY_POLICY_BACKEND``, else ``portable``, the same bits on every CPU;
    ``torch``: the model's own ``predict``); any other object with ``predict(obs, deterministic=)`` is
    used as it is."""

    def __init__(self, model, env, scale: float, backend: str | None = None) -> None:
        from agents.portable_policy import inference_policy, is_sb3_model

        self.model = inference_policy(model, backend) if is_sb3_model(model) else model
        self.scale = float(scale)
        self.controller = _controller_for(env)

    def reset(self, index: int = 0) -> None:
        self.controller.reset(0)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if episode_start is not None and np.atleast_1d(episode_start)[0]:
            self.controller.reset(0)
        base, _ = self.controller.predict(observation)
        residual, _ = self.model.predict(augment(observation, self.controller.phase(), base), deterministic=deterministic)
        return combine(base, residual, self.scale), state
