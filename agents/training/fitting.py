"""Fitting a student's network to labelled steps: the losses of ``berry distill`` and the one
minimiser they share (Adam over shuffled batches).

The motion and servo commands are fitted by mean squared error, the cut command as the decision it
is, by a logistic loss on its margin over ``CUT_THRESHOLD``; :func:`fit_targets` moves the servo's
shut labels past the bound where ``close_margin`` says so.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from berry_env.tasks.base import CUT_COMMAND, CUT_THRESHOLD, SERVO_COMMAND

CUT_MARGIN_SCALE = 4.0
"""[-] the logistic loss's scale on the cut command's margin: ours, a command 0.5 past the
threshold (0 or 1) costs softplus(-2), 0.13, where the squared error of a motion command 0.5 off
costs 0.25."""


class SpacesOnly(gym.Env):
    """An env with given spaces that is never stepped (SB3 builds a model from an env's spaces)."""

    def __init__(self, observation_space, action_space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


def label_of(action) -> np.ndarray:
    """The label a teacher's ``action`` gives a step: the action as float32, clipped to [-1, 1]
    (the action box of the Pick envs)."""
    return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)


def cut_weight_of(labels: np.ndarray, setting) -> float:
    """The weight of the cut command's error on steps whose label cuts: ``setting``, or for
    ``"balanced"`` the ratio of steps without a cut to steps with one (1 if there are none)."""
    cuts = int(np.count_nonzero(labels[:, CUT_COMMAND] > CUT_THRESHOLD))
    if setting != "balanced":
        return float(setting)
    return (len(labels) - cuts) / cuts if cuts else 1.0


def fit_targets(labels: np.ndarray, close_margin: float = 0.0, where: np.ndarray | None = None) -> np.ndarray:
    """The values the student's motion and servo commands are fitted to: the labels, with a servo
    label that shuts the fingers (-1, the action's bound) moved ``close_margin`` past the bound
    (on the steps where ``where`` is true, if given: the teacher closing on the target).
    The env clips a command to the bound, so a command past it shuts the fingers as -1 does; fitted
    on states whose labels mix shut and open, the command then shuts the fingers when enough of
    them shut, where without the margin it is their mean, which holds the fingers part-open."""
    targets = np.array(labels, dtype=np.float32, copy=True)
    if close_margin:
        shut = targets[:, SERVO_COMMAND] <= -1.0
        if where is not None:
            shut &= np.asarray(where, dtype=bool)
        targets[shut, SERVO_COMMAND] = -1.0 - close_margin
    return targets


def fit(model, inputs: np.ndarray, labels: np.ndarray, epochs: int, batch_size: int, rng: np.random.Generator,
        cut_weight: float = 1.0, close_margin: float = 0.0, margin_where: np.ndarray | None = None) -> float:
    """Fit the student's deterministic action to ``labels``: mean squared error on the motion and
    servo commands (the servo's shut label moved ``close_margin`` past -1 where ``margin_where``:
    :func:`fit_targets`), a logistic loss on the cut command's margin over ``CUT_THRESHOLD``
    (weighted by ``cut_weight`` on steps whose label cuts); the last epoch's mean loss per step."""
    import torch

    policy = model.policy
    cuts = labels[:, CUT_COMMAND] > CUT_THRESHOLD
    labels = fit_targets(labels, close_margin, margin_where)
    sign_all = torch.as_tensor(np.where(cuts, 1.0, -1.0).astype(np.float32))
    w_all = torch.as_tensor(np.where(cuts, cut_weight, 1.0).astype(np.float32))
    x_all = torch.as_tensor(inputs, dtype=torch.float32)
    y_all = torch.as_tensor(labels, dtype=torch.float32)

    def batch_loss(idx):
        mean = policy.get_distribution(x_all[idx]).distribution.mean
        motion = ((mean[:, :CUT_COMMAND] - y_all[idx, :CUT_COMMAND]) ** 2).sum(dim=1)
        margin = CUT_MARGIN_SCALE * (mean[:, CUT_COMMAND] - CUT_THRESHOLD) * sign_all[idx]
        decision = w_all[idx] * torch.nn.functional.softplus(-margin)
        return (motion + decision).mean()

    return minimise(policy, len(inputs), batch_loss, epochs, batch_size, rng)


def minimise(policy, n: int, batch_loss, epochs: int, batch_size: int, rng: np.random.Generator) -> float:
    """Adam on ``policy``'s optimizer: ``epochs`` passes over ``n`` steps in a fresh order from ``rng``
    each, in batches of ``batch_size``, ``batch_loss(idx)`` the mean loss of the steps ``idx`` (a
    tensor of indices); the last epoch's mean loss per step."""
    import torch

    policy.set_training_mode(True)
    loss_value = float("nan")
    for _ in range(epochs):
        order = rng.permutation(n)
        total = 0.0
        for start in range(0, n, batch_size):
            idx = torch.as_tensor(order[start:start + batch_size])
            loss = batch_loss(idx)
            policy.optimizer.zero_grad()
            loss.backward()
            policy.optimizer.step()
            total += float(loss.detach()) * len(idx)
        loss_value = total / n
    policy.set_training_mode(False)
    return loss_value


__all__ = ["CUT_MARGIN_SCALE", "SpacesOnly", "cut_weight_of", "fit", "fit_targets", "label_of", "minimise"]
