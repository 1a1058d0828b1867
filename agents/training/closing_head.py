"""Fitting a student's closing head (``agents.inference.closing_head``): a fresh head on the
student's input, and its logistic fit to the teacher's closing flags."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from agents.training.fitting import SpacesOnly, minimise


def new_closing_head(student_model, net_arch: list[int], seed: int, learning_rate: float):
    """A fresh head for ``student_model`` (an SB3 PPO student of ``berry distill``): its input
    space and features extractor (the standardising statistics copied), hidden layers
    ``net_arch``, a one-dimensional output."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    space = student_model.observation_space
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    venv = make_vec_env(lambda: SpacesOnly(space, action_space), n_envs=1)
    extractor = type(student_model.policy.features_extractor)
    policy_kwargs = {"net_arch": list(net_arch), "features_extractor_class": extractor}
    head = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, learning_rate=learning_rate,
               policy_kwargs=policy_kwargs)
    head.policy.features_extractor.load_state_dict(student_model.policy.features_extractor.state_dict())
    return head


def fit_closing_head(head, inputs: np.ndarray, closing: np.ndarray, epochs: int, batch_size: int,
                     rng: np.random.Generator) -> float:
    """Fit the head's output (the Gaussian's mean: the logit) to the teacher's closing flags by the
    logistic loss ``softplus(-logit)`` where the teacher was closing and ``softplus(logit)`` where
    not, unweighted, ``epochs`` passes of Adam; the last epoch's mean loss per step."""
    import torch

    if len(inputs) != len(closing):
        raise ValueError(f"fit_closing_head: {len(inputs)} inputs but {len(closing)} closing flags")
    policy = head.policy
    sign_all = torch.as_tensor(np.where(np.asarray(closing, dtype=bool), 1.0, -1.0).astype(np.float32))
    x_all = torch.as_tensor(np.asarray(inputs), dtype=torch.float32)

    def batch_loss(idx):
        logit = policy.get_distribution(x_all[idx]).distribution.mean[:, 0]
        return torch.nn.functional.softplus(-logit * sign_all[idx]).mean()

    return minimise(policy, len(inputs), batch_loss, epochs, batch_size, rng)


__all__ = ["fit_closing_head", "new_closing_head"]
