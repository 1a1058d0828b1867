"""A features extractor that standardises a flat Box observation with a fixed mean and spread.

An observation's positions are scaled by 0.35 m (``berry_env.observation.DISPLACEMENT_SCALE``), so
the millimetres the cut depends on are differences of 0.003 in the network's input.
``StandardisingExtractor`` computes ``(x - mean) / std`` per input before the MLP, with ``mean`` and
``std`` torch buffers: saved in the model's state dict, not trained, set once from data with
:func:`set_statistics` (``berry distill`` does so from the teacher's first round).  With the
buffers at 0 and 1 it is SB3's ``FlattenExtractor``.  ``agents.inference.portable`` evaluates it
elementwise in float64, so a model using it keeps the same bits on every CPU.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

MIN_STD = 1e-2
"""[-] the smallest spread used, in the observation's own scaled units: an input that hardly varies
in the data (a sensor that reads the same all along) is divided by this instead of by its own
near-zero spread, so that other states' values of it stay of order 100 at most (ours)."""


class StandardisingExtractor(BaseFeaturesExtractor):
    """Flatten, then ``(x - mean) / std`` with fixed per-input buffers (``features_dim`` = the
    flattened observation size)."""

    def __init__(self, observation_space: spaces.Box) -> None:
        size = int(np.prod(observation_space.shape))
        super().__init__(observation_space, features_dim=size)
        self.flatten = torch.nn.Flatten()
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("std", torch.ones(size))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return (self.flatten(observations) - self.mean) / self.std


def set_statistics(extractor: StandardisingExtractor, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Set ``extractor``'s mean and spread from a batch of flat inputs (rows): the column means and
    standard deviations, each spread at least ``MIN_STD``; returns them (float32)."""
    x = np.asarray(inputs, dtype=np.float64).reshape(len(inputs), -1)
    mean = x.mean(axis=0).astype(np.float32)
    std = np.maximum(x.std(axis=0), MIN_STD).astype(np.float32)
    with torch.no_grad():
        extractor.mean.copy_(torch.as_tensor(mean))
        extractor.std.copy_(torch.as_tensor(std))
    return mean, std


__all__ = ["MIN_STD", "StandardisingExtractor", "set_statistics"]
