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
``agents.inference.portable.inference_policy``, so the decision is the same on every CPU.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HEAD_FILE = "closing_head.zip"
"""The head's file name beside a distillation round's ``model.zip``."""
SHUT_COMMAND = -1.0
"""[-] the opening command the student is given when its head says closing: the action's lower
bound, fingers shut (the teacher's label on every closing step)."""


def says_closing(head, x: np.ndarray) -> bool:
    """The head's decision on one student input: its deterministic action above 0."""
    action, _ = head.predict(x, deterministic=True)
    return bool(np.asarray(action).reshape(-1)[0] > 0.0)


def load_closing_head(path: str | Path, backend: str | None = None):
    """The closing head saved at ``path`` (the file a student's saved config names by
    ``closing_head_file``, beside its model) as an inference policy with ``backend``."""
    from stable_baselines3 import PPO

    from agents.inference.portable import inference_policy

    return inference_policy(PPO.load(path, device="cpu"), backend)


__all__ = ["HEAD_FILE", "SHUT_COMMAND", "load_closing_head", "says_closing"]
