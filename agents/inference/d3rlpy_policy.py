"""A d3rlpy model that ``berry offline`` trained, as a policy the evaluator runs.

``berry offline`` saves ``OUT/model.d3`` (d3rlpy's ``save``: the networks, their scalers and the
algorithm's config) with ``OUT/config.yaml`` beside it, which names the env, its kwargs and the
``history`` the model's input stacks.  :func:`d3rlpy_policy` is a ``module:factory`` policy::

    berry eval --policy agents.inference.d3rlpy_policy:d3rlpy_policy \\
        --policy-options '{"model": "runs/iql_dense_cameras/model.d3"}' --env-kwargs '{"obs_mode": "cameras"}'

It acts on the last ``history`` observations through ``agents.inference.history.HistoryPolicy``,
the input a ``berry distill`` student acts on, and gives the model's greedy action
(``predict``: the Gaussian's mean through its squashing, in the action box).  d3rlpy (the
``offline`` extra) is imported only when a model is loaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from agents.inference.history import HistoryPolicy

CONFIG_FILE = "config.yaml"
"""The settings saved beside a model by ``berry offline``."""
INSTALL_HINT = "pip install -e '.[offline]' (d3rlpy==2.8.0)"
"""How to install what loading a model needs."""


def require_d3rlpy():
    """The ``d3rlpy`` module; ImportError saying what to install where it is missing."""
    try:
        import d3rlpy
    except ImportError as exc:
        raise ImportError(f"a berry offline model needs d3rlpy ({exc}): {INSTALL_HINT}") from exc
    return d3rlpy


class GreedyActor:
    """A d3rlpy algorithm's greedy action for one flat input, behind SB3's ``predict``."""

    def __init__(self, algo) -> None:
        self.algo = algo

    def predict(self, x, state=None, episode_start=None, deterministic: bool = True):
        action = self.algo.predict(np.asarray(x, dtype=np.float32)[None])[0]
        return np.asarray(action, dtype=np.float32), state


def saved_config(model: str | Path) -> dict:
    """The ``config.yaml`` saved beside the model file ``model``; ValueError naming the file where
    either is missing."""
    model = Path(model)
    if not model.is_file():
        raise ValueError(f"d3rlpy model {str(model)!r} is not a file")
    config = model.parent / CONFIG_FILE
    if not config.is_file():
        raise ValueError(f"d3rlpy model {str(model)!r} has no {CONFIG_FILE} beside it (berry offline writes one)")
    return yaml.safe_load(config.read_text(encoding="utf-8"))


def d3rlpy_policy(env, model: str):
    """The policy of the d3rlpy model file ``model`` for ``env``: its greedy action on the last
    ``history`` observations (``HistoryPolicy``).  ValueError where ``env``'s observation mode or
    shape is not the one the model was trained on (pass its ``obs_mode`` in ``--env-kwargs``)."""
    cfg = saved_config(model)
    want = (cfg.get("env_kwargs") or {}).get("obs_mode")
    have = getattr(env.unwrapped, "obs_mode", None)
    if want is not None and have != want:
        raise ValueError(f"d3rlpy model {model!r} was trained on obs_mode={want!r}, the env has obs_mode={have!r} "
                         f"(pass --env-kwargs '{{\"obs_mode\": \"{want}\"}}')")
    history = int(cfg["history"])
    algo = require_d3rlpy().load_learnable(str(model), device="cpu:0")
    expected = (history * int(np.prod(env.observation_space.shape)),)
    if tuple(algo.impl.observation_shape) != expected:
        raise ValueError(f"d3rlpy model {model!r} takes inputs of shape {tuple(algo.impl.observation_shape)}, "
                         f"this env's {history} stacked observations have shape {expected}")
    return HistoryPolicy(GreedyActor(algo), history)


__all__ = ["CONFIG_FILE", "INSTALL_HINT", "GreedyActor", "d3rlpy_policy", "require_d3rlpy", "saved_config"]
