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

Two options change what the correction acts on:

* ``gate``: ``"always"`` (the default), or ``"after_backoff"`` (the oracle base only): the
  correction acts from the step at which the oracle first backs off a target riding on the
  gripper, and the oracle acts alone until then.  Most episodes never back off, and the oracle
  misses many of those that do (it backs off in 37 of 300 PickDense validation episodes and picks
  23 of them: 14 of its 23 misses; ``python benchmarks/oracle_failures.py --variants``); gated, an
  episode with no back-off is the oracle's to the bit, and the agent learns only where the
  oracle's own strategy runs out.  The wrapper plays each episode's steps before the gate
  opens with the oracle alone and skips episodes that end before it does, so the agent's episodes
  start at the first back-off.
* ``opening``: the correction also acts on the opening (action 3), so the agent can open the
  fingers wider or less wide than the oracle; the cut (action 4) stays the base's.

``ResidualWrapper`` is the env the agent trains in; ``ResidualAgent`` runs a trained model the
same way for evaluation (same observation, same gate, same combination).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from baselines.oracle import OraclePolicy
from baselines.paper_controller import PaperController, Phase

N_PHASES = len(Phase)
PICK_ACTION_SIZE = 5
RESIDUAL_DIMS = 3  # motion x, y, z; never the cut
OPENING_DIMS = 4  # motion x, y, z and the opening (the ``opening`` option)
RESIDUAL_BASES = ("controller", "oracle")
"""The scripted policies a residual can correct (the ``residual_base`` key of a train config)."""
RESIDUAL_GATES = ("always", "after_backoff")
"""When the correction acts (the ``residual_gate`` key of a train config)."""
MAX_SKIPPED_EPISODES = 1000
"""How many episodes in a row a gated wrapper plays with the base alone, none opening the gate,
before it stops with an error (ours: 1000 episodes without a back-off means the env has none to
offer; the oracle backs off in 37 of 300 PickDense validation episodes)."""


class ControllerBase:
    """The paper's controller as a residual's base; its state features: its phase, one-hot."""

    n_features = N_PHASES

    def __init__(self, env) -> None:
        inner = env.unwrapped
        self.policy = PaperController(geometry=inner.geometry, ir_spec=inner.ir_spec,
                                      calibration=inner.ir_sensors.calibration)

    def reset(self) -> None:
        self.policy.reset(0)

    def gate_open(self, gate: str) -> bool:
        """Whether the correction acts now; the controller has only the ``"always"`` gate."""
        return True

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

    def gate_open(self, gate: str) -> bool:
        """Whether the correction acts now: always, or (``"after_backoff"``) once the oracle has
        backed off in this episode (as of its last proposal)."""
        return gate == "always" or self.policy.backed_off()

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


def check_gate(gate: str, base: str) -> str:
    """``gate``, or ValueError if it is not one of ``RESIDUAL_GATES`` or needs another base."""
    if gate not in RESIDUAL_GATES:
        raise ValueError(f"residual gate must be one of {RESIDUAL_GATES}, got {gate!r}")
    if gate != "always" and base != "oracle":
        raise ValueError(f"residual gate {gate!r} needs residual base 'oracle', got {base!r}")
    return gate


def correction_dims(opening: bool) -> int:
    """How many actions the correction has: the motion (3), and the opening too with ``opening``."""
    return OPENING_DIMS if opening else RESIDUAL_DIMS


def augment(obs: np.ndarray, features: np.ndarray, base_action: np.ndarray) -> np.ndarray:
    """The agent's observation: the env's, the base's state features and its proposed action."""
    return np.concatenate([np.asarray(obs, dtype=np.float32), np.asarray(features, dtype=np.float32),
                           np.asarray(base_action, dtype=np.float32)])


def combine(base_action: np.ndarray, residual: np.ndarray, scale: float, dims: int = RESIDUAL_DIMS) -> np.ndarray:
    """The action sent to the env: the base's plus the scaled correction on its first ``dims``
    actions (3: the motion; 4: the opening too), clipped to [-1, 1]."""
    out = np.array(base_action, dtype=np.float32)
    out[:dims] = np.clip(out[:dims] + scale * np.asarray(residual, dtype=np.float32)[:dims], -1.0, 1.0)
    return out


class ResidualWrapper(gym.Wrapper):
    """A Pick env seen through a base policy (``base``, one of ``RESIDUAL_BASES``): actions are
    corrections to its actions, from the step the ``gate`` (one of ``RESIDUAL_GATES``) opens, on
    the motion and, with ``opening``, the opening too."""

    def __init__(self, env: gym.Env, scale: float = 0.5, base: str = "controller", gate: str = "always",
                 opening: bool = False) -> None:
        super().__init__(env)
        if env.action_space.shape != (PICK_ACTION_SIZE,):
            raise ValueError(f"ResidualWrapper needs a Pick env (5 actions), got action space {env.action_space}")
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"residual scale must be a finite number > 0, got {scale!r}")
        self.scale = float(scale)
        self.gate = check_gate(gate, base)
        self.dims = correction_dims(bool(opening))
        self.base = make_base(base, env)
        low, high = env.observation_space.low, env.observation_space.high
        n = self.base.n_features
        self.observation_space = spaces.Box(
            np.concatenate([low, np.zeros(n), -np.ones(PICK_ACTION_SIZE)]).astype(np.float32),
            np.concatenate([high, np.ones(n), np.ones(PICK_ACTION_SIZE)]).astype(np.float32),
            dtype=np.float32,
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.dims,), dtype=np.float32)
        self._base_action = None
        self.skipped_episodes = 0
        """Episodes the last ``reset`` played with the base alone because they ended before the
        gate opened."""

    def _propose(self, obs):
        self._base_action, features = self.base.propose(obs)
        return augment(obs, features, self._base_action)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.base.reset()
        augmented = self._propose(obs)
        self.skipped_episodes = 0
        while not self.base.gate_open(self.gate):  # the base alone until the gate opens
            obs, _, term, trunc, info = self.env.step(self._base_action)
            if term or trunc:  # ended before the gate opened: the next episode of the env's RNG
                self.skipped_episodes += 1
                if self.skipped_episodes >= MAX_SKIPPED_EPISODES:
                    raise RuntimeError(f"residual gate {self.gate!r} stayed shut for {self.skipped_episodes} "
                                       f"episodes in a row of {self.env.spec.id if self.env.spec else self.env}")
                obs, info = self.env.reset(options=kwargs.get("options"))
                self.base.reset()
            augmented = self._propose(obs)
        return augmented, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.dims,) or not np.all(np.isfinite(a)):
            raise ValueError(f"residual action must be {self.dims} finite numbers, got {action!r}")
        obs, reward, term, trunc, info = self.env.step(combine(self._base_action, a, self.scale, self.dims))
        return self._propose(obs), reward, term, trunc, info


class ResidualAgent:
    """A trained residual model and its base policy (``base``, one of ``RESIDUAL_BASES``), with
    SB3's ``predict`` (single env); ``gate`` and ``opening`` as ``ResidualWrapper``'s (before the
    gate opens the base acts alone and the model is not asked).

    An SB3 model computes its corrections through ``agents.inference.portable.inference_policy`` with
    ``backend`` (None: ``$BERRY_POLICY_BACKEND``, else ``portable``, the same bits on every CPU;
    ``torch``: the model's own ``predict``); any other object with ``predict(obs, deterministic=)`` is
    used as it is."""

    def __init__(self, model, env, scale: float, backend: str | None = None, base: str = "controller",
                 gate: str = "always", opening: bool = False) -> None:
        from agents.inference.portable import inference_policy, is_sb3_model

        self.model = inference_policy(model, backend) if is_sb3_model(model) else model
        self.scale = float(scale)
        self.gate = check_gate(gate, base)
        self.dims = correction_dims(bool(opening))
        self.base = make_base(base, env)

    def reset(self, index: int = 0) -> None:
        self.base.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        if episode_start is not None and np.atleast_1d(episode_start)[0]:
            self.base.reset()
        base_action, features = self.base.propose(observation)
        if not self.base.gate_open(self.gate):
            return np.array(base_action, dtype=np.float32), state
        residual, _ = self.model.predict(augment(observation, features, base_action), deterministic=deterministic)
        return combine(base_action, residual, self.scale, self.dims), state
