"""The policy of an RLlib PPO checkpoint (``berry train``'s ``OUT_DIR/checkpoint`` of a ``backend:
rllib`` config), with SB3's ``predict``; it needs the ``ray`` extra."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from berry_env import portable_math as pm


class RLlibPolicy:
    """The policy of an RLlib PPO checkpoint (``train``'s ``out_dir/checkpoint``) with SB3's
    ``predict``: the action distribution's mean (deterministic), clipped to the action space; with
    ``sample=True``, an action drawn from the distribution (the diagonal Gaussian RLlib trains and,
    by default, evaluates with) from a generator seeded per episode by ``seed`` (SB3's
    ``deterministic`` flag is then not heeded)."""

    def __init__(self, env, checkpoint: str | Path, sample: bool = False) -> None:
        import torch
        from ray.rllib.core import DEFAULT_MODULE_ID
        from ray.rllib.core.rl_module.rl_module import RLModule

        path = Path(checkpoint) / "learner_group" / "learner" / "rl_module" / DEFAULT_MODULE_ID
        self.module = RLModule.from_checkpoint(str(path.resolve()))
        self.torch = torch
        self.low, self.high = env.action_space.low, env.action_space.high
        self.size = int(np.prod(env.action_space.shape))
        self.sample = bool(sample)
        self.rng = np.random.default_rng(0)

    def seed(self, seed: int) -> None:
        """Seed the draws of ``sample=True`` (the evaluator calls this before each episode)."""
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = self.torch.as_tensor(np.asarray(observation, dtype=np.float32)[None])
        with self.torch.no_grad():
            out = self.module.forward_inference({"obs": obs})
        inputs = out["action_dist_inputs"][0].numpy().astype(np.float64)
        action = inputs[: self.size]
        if self.sample:  # [mean, log std]: RLlib's diagonal Gaussian
            action = action + pm.exp(inputs[self.size : 2 * self.size]) * self.rng.normal(size=self.size)
        return np.clip(action, self.low, self.high).astype(np.float32), state


__all__ = ["RLlibPolicy"]
