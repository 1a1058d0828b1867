"""Residual policies: a learned correction on top of a scripted base policy.

The learned policy does not replace the base policy; it corrects it.  At each step the base
proposes an action; the agent sees the observation, the base's state (features of its phase) and
its proposed action, and outputs a correction for the mount's motion (actions 0-2), scaled by
``scale``.  The opening (action 3) and the cut decision (action 4) stay the base's.  Two bases
(``RESIDUAL_BASES``):

* ``controller`` (the default): the paper's controller (``PaperController``, default
  observations only); its state is its phase, one-hot.  The agent can move the gripper
  differently while the controller searches, aligns and swallows: the alignment and swallowing
  phase that the learned policies are trained for.
* ``oracle``: the privileged scripted reference (``baselines.oracle.OraclePolicy``, which reads
  the simulator's state); its state is its three flags (opened, backing off, closing).  A
  correction learned on top of it is a privileged policy, a reference as the oracle is.

``ResidualWrapper`` is the env the agent trains in; ``ResidualAgent`` runs a trained model the
same way for evaluation (same observation, same combination).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from baselines.oracle import OraclePolicy
from baselines.paper_controller import PaperController, Phase

N_PHASES = len(Phase)
PICK_ACTION_SIZE = 5
RESIDUAL_DIMS = 3  # motion x, y, z; never the opening or the cut
RESIDUAL_BASES = ("controller", "oracle")
"""The scripted policies a residual can correct (the ``residual_base`` key of a train config)."""


class ControllerBase:
    """The paper's controller as a residual's base; its state features: its phase, one-hot."""

    n_features = N_PHASES

    def __init__(self, env) -> None:
        inner = env.unwrapped
        self.policy = PaperController(geometry=inner.geometry, ir_spec=inner.ir_spec,
                                      calibration=inner.ir_sensors.calibration)

    def reset(self) -> None:
        self.policy.reset(0)

    def propose(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """(the controller's action, its phase one-hot) for this step's observation."""
        action, _ = self.policy.predict(obs)
        one_hot = np.zeros(N_PHASES, dtype=np.float32)
        one_hot[int(self.policy.phase())] = 1.0
        return action, one_hot


class OracleBase:
    """The privileged oracle as a residual's base; its state features: its three flags."""

    n_features = 3

    def __init__(self, env) -> None:
        self.policy = OraclePolicy(env)

    def reset(self) -> None:
        self.policy.reset()

    def propose(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """(the oracle's action, its flags as 0/1: opened, backing off, closing) after this step's
        decision."""
        action, _ = self.policy.predict(obs)
        return action, self.policy.flags()


_BASES = {"controller": ControllerBase, "oracle": OracleBase}


def make_base(name: str, env):
    """The residual base ``name`` (one of ``RESIDUAL_BASES``) acting in ``env``."""
    if name not in _BASES:
        raise ValueError(f"residual base must be one of {RESIDUAL_BASES}, got {name!r}")
    return _BASES[name](env)


def augment(obs: np.ndarray, features: np.ndarray, base_action: np.ndarray) -> np.ndarray:
    """The agent's observation: the env's, the base's state features and its proposed action."""
    return np.concatenate([np.asarray(obs, dtype=np.float32), np.asarray(features, dtype=np.float32),
                           np.asarray(base_action, dtype=np.float32)])


def combine(base_action: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The action sent to the env: the base's plus the scaled correction on dims 0-2, clipped."""
    out = np.array(base_action, dtype=np.float32)
    out[:RESIDUAL_DIMS] = np.clip(out[:RESIDUAL_DIMS] + scale * np.asarray(residual, dtype=np.float32)[:RESIDUAL_DIMS],
                                  -1.0, 1.0)
    return out


class ResidualWrapper(gym.Wrapper):
    """A Pick env seen through a base policy (``base``, one of ``RESIDUAL_BASES``): actions are
    corrections to its actions."""

    def __init__(self, env: gym.Env, scale: float = 0.5, base: str = "controller") -> None:
        super().__init__(env)
        if env.action_space.shape != (PICK_ACTION_SIZE,):
            raise ValueError(f"ResidualWrapper needs a Pick env (5 actions), got action space {env.action_space}")
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"residual scale must be a finite number > 0, got {scale!r}")
        self.scale = float(scale)
        self.base = make_base(base, env)
        low, high = env.observation_space.low, env.observation_space.high
        n = self.base.n_features
        self.observation_space = spaces.Box(
            np.concatenate([low, np.zeros(n), -np.ones(PICK_ACTION_SIZE)]).astype(np.float32),
            np.concatenate([high, np.ones(n), np.ones(PICK_ACTION_SIZE)]).astype(np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(RESIDUAL_DIMS,), dtype=np.float32)
        self._base_action = None

    def _propose(self, obs):
        self._base_action, features = self.base.propose(obs)
        return augment(obs, features, self._base_action)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.base.reset()
        return self._propose(obs), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (RESIDUAL_DIMS,) or not np.all(np.isfinite(a)):
            raise ValueError(f"residual action must be {RESIDUAL_DIMS} finite numbers, got {action!r}")
        obs, reward, term, trunc, info = self.env.step(combine(self._base_action, a, self.scale))
        return self._propose(obs), reward, term, trunc, info


class ResidualAgent:
    """A trained residual model and its base policy (``base``, one of ``RESIDUAL_BASES``), with
    SB3's ``predict`` (single env).

    An SB3 model computes its corrections through ``agents.portable_policy.inference_policy`` with
    ``backend`` (None: ``$BERRY_POLICY_BACKEND``, else ``portable``, the same bits on every CPU;
    ``torch``: the model's own ``predict``); any other object with ``predict(obs, deterministic=)`` is
    used as it is."""

    def __init__(self, model, env, scale: float, backend: str | None = None, base: str = "controller") -> None:
        from agents.portable_policy import inference_policy, is_sb3_model

        self.model = inference_policy(model, backend) if is_sb3_model(model) else model
        self.scale = float(scale)
        self.base = make_base(base, env)

    def reset(self, index: int = 0) -> None:
        self.base.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if episode_start is not None and np.atleast_1d(episode_start)[0]:
            self.base.reset()
        base_action, features = self.base.propose(observation)
        residual, _ = self.model.predict(augment(observation, features, base_action), deterministic=deterministic)
        return combine(base_action, residual, self.scale), state
