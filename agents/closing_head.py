"""A distilled student's closing decision: a second network on the student's input that says
whether its teacher would be closing the fingers on the target now, and, when it says so, sets the
student's opening command to -1 (the fingers shut).

A student fitted by mean squared error to labels that mix shut (-1) and open commands in similar
states (the teacher closes from some of them and not yet from others) learns their mean there: a
command that holds the fingers part-open, so the servo never reads closed and the cut never comes
(``benchmarks/student_failures.py`` reports these misses as a closing stall).  Closing is a
decision, as the cut is, and the teacher takes it once and keeps it: the oracle's ``closing()``
flag stays on from its first step to the end of the episode.  The head is fitted to that flag
(recorded by ``berry distill``'s ``collect`` at every labelled step) by a logistic loss on its
output, unweighted, so it says "closing" where the teacher closes from more of the data's states
like this one than not (the decision of least error when a false close and a missed close count
alike); the student's own motion, opening and cut commands are kept everywhere else.

The head is an SB3 ``PPO`` actor (``MlpPolicy``, the student's ``net_arch`` and standardising
extractor, whose statistics it copies from the student) with a one-dimensional action in [-1, 1]:
its deterministic action is the logit clipped to that box, whose sign is the decision (closing
when above 0).  It is saved beside the student (``closing_head.zip``, named by the
``closing_head_file`` key of the student's saved config) and evaluated through
``agents.portable_policy.inference_policy``, so the decision is the same on every CPU.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

HEAD_FILE = "closing_head.zip"
"""The head's file name beside a distillation round's ``model.zip``."""
SHUT_COMMAND = -1.0
"""[-] the opening command the student is given when its head says closing: the action's lower
bound, fingers shut (the teacher's label on every closing step)."""


def new_closing_head(student_model, net_arch: list[int], seed: int, learning_rate: float):
    """A fresh head for ``student_model`` (an SB3 PPO student of ``berry distill``): its input
    space and features extractor (the standardising statistics copied), hidden layers
    ``net_arch``, a one-dimensional output."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from agents.distill import SpacesOnly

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

    from agents.distill import minimise

    if len(inputs) != len(closing):
        raise ValueError(f"fit_closing_head: {len(inputs)} inputs but {len(closing)} closing flags")
    policy = head.policy
    sign_all = torch.as_tensor(np.where(np.asarray(closing, dtype=bool), 1.0, -1.0).astype(np.float32))
    x_all = torch.as_tensor(np.asarray(inputs), dtype=torch.float32)

    def batch_loss(idx):
        logit = policy.get_distribution(x_all[idx]).distribution.mean[:, 0]
        return torch.nn.functional.softplus(-logit * sign_all[idx]).mean()

    return minimise(policy, len(inputs), batch_loss, epochs, batch_size, rng)


def says_closing(head, x: np.ndarray) -> bool:
    """The head's decision on one student input: its deterministic action above 0."""
    action, _ = head.predict(x, deterministic=True)
    return bool(np.asarray(action).reshape(-1)[0] > 0.0)


def load_closing_head(model_path: str | Path, meta: dict, backend: str | None = None):
    """The head named by a student's saved config (``meta["closing_head_file"]``, a file beside the
    model at ``model_path``) as an inference policy, or None where the config names none."""
    name = meta.get("closing_head_file")
    if not name:
        return None
    from stable_baselines3 import PPO

    from agents.portable_policy import inference_policy

    path = Path(model_path).parent / str(name)
    if not path.is_file():
        raise ValueError(f"the student's config names the closing head {name!r}, but {str(path)!r} is not a file")
    return inference_policy(PPO.load(path, device="cpu"), backend)


__all__ = ["HEAD_FILE", "SHUT_COMMAND", "fit_closing_head", "load_closing_head", "new_closing_head", "says_closing"]
