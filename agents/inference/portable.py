"""The deterministic action of a stable-baselines3 MLP policy, computed the same to the bit on every CPU.

torch's float32 inference picks its kernels by CPU capability: MKL / oneDNN choose GEMM kernels by
instruction set (``MKL_CBWR``, ``ATEN_CPU_CAPABILITY``), vectorised activations are dispatched the
same way, and the thread count changes how a sum is split.  The same observation can then give an
action that differs in its last bits on another machine, and a chaotic episode goes its own way
from there.  ``PortablePolicy`` reads the policy's weights once (float32, widened to float64) and
evaluates the actor with operations whose result IEEE 754 fixes and whose order this module fixes:

* a linear layer is an elementwise product followed by ``ndarray.sum`` over the contiguous last
  axis, which numpy computes by pairwise summation in an order set by the length alone (no BLAS:
  ``np.dot``, ``@``, ``einsum`` and ``matmul`` go to OpenBLAS, whose kernel depends on the CPU);
* ReLU is ``np.maximum``, Hardtanh ``np.clip``;
* tanh is ``portable_tanh``, built from +, -, *, / and ``ldexp`` only.  Neither numpy's ``np.tanh``
  (SIMD-dispatched) nor libm's ``tanh`` qualifies: glibc's ``tanh`` calls ``expm1``, which glibc
  dispatches on FMA, so ``math.tanh`` changes in the last bit on a CPU without FMA;
* the post-processing is SB3's ``BasePolicy.predict``: the observation cast to float32, the action
  rounded to float32, then clipped to the action space (PPO, A2C: no squashing) or, for a squashed
  actor (SAC, TQC, TD3), unscaled from [-1, 1] to the action space in float32 as SB3 does.

Supported: ``ActorCriticPolicy`` (PPO, A2C) with a diagonal Gaussian action distribution, and the
actors of SAC, TQC (sb3-contrib) and TD3 / DDPG, each with a flattening features extractor (SB3's
``MlpPolicy``, or ``agents.inference.standardise.StandardisingExtractor``: (x - mean) / std, elementwise in
float64) over a Box observation, Box actions, layers ``Linear``, ``ReLU``, ``Tanh``,
``Identity``, ``Hardtanh``.  Anything else (CNN or dict features extractors, recurrent policies,
gSDE, discrete actions, other activations) raises ``ValueError`` naming it; the caller can then
keep torch's ``predict`` for that model.  The actions agree with torch's to float32 rounding
(see tests/test_portable_policy.py for the tolerance); they are not bit-identical to torch's, whose
float32 sums are rounded in a different order.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

# ln 2 split as fdlibm splits it: LN2_HI has 32 trailing zero bits, so k * LN2_HI is exact for |k| < 2**20.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
# 1 / n! for n = 1 .. 14, rounded from exact fractions: the Taylor coefficients of expm1 (for |r| <= ln 2 / 2
# the series' truncation is below 1e-17 relative).
_INV_FACT = tuple(float(Fraction(1, math.factorial(n))) for n in range(1, 15))


def _expm1_nonneg(y: np.ndarray) -> np.ndarray:
    """exp(y) - 1 for float64 ``y`` in [0, 44], from +, -, *, ``rint`` and ``ldexp`` only: y = k ln 2 + r
    with |r| <= ln 2 / 2, expm1(r) by its Taylor series in Horner form, then
    expm1(y) = 2^k expm1(r) + (2^k - 1) (both terms exact scalings; 2^k - 1 exact for k <= 53)."""
    k = np.rint(y * _INV_LN2)
    r = (y - k * _LN2_HI) - k * _LN2_LO
    p = np.full_like(r, _INV_FACT[-1])
    for c in _INV_FACT[-2::-1]:  # p = 1/1! + r/2! + r^2/3! + ...
        p = p * r + c
    em1_r = r * p
    ki = k.astype(np.int64)
    return np.where(ki == 0, em1_r, np.ldexp(em1_r, ki) + (np.ldexp(1.0, ki) - 1.0))


def portable_tanh(x) -> np.ndarray:
    """tanh of a float64 array, elementwise, from IEEE basic arithmetic, ``rint`` and ``ldexp`` only, so
    the same bits on every CPU and with every libm (within 4 ulp of the exact tanh and of glibc's: far
    below the float32 rounding of a policy's output; NaN stays NaN, the sign of zero is kept).

    tanh(x) = sign(x) t / (t + 2) with t = expm1(2 |x|), which loses no accuracy near 0; 1 for |x| > 22
    (tanh(22) rounds to 1 in float64)."""
    x = np.asarray(x, dtype=np.float64)
    nan = np.isnan(x)
    a = np.where(nan, 0.0, np.abs(x))
    t = _expm1_nonneg(np.minimum(2.0 * a, 44.0))
    out = np.where(a > 22.0, 1.0, t / (t + 2.0))
    out = np.where(nan, x, out)
    return np.copysign(out, x)


def _linear(weight: np.ndarray, bias: np.ndarray | None, x: np.ndarray) -> np.ndarray:
    """``x @ weight.T + bias`` for ``x`` of shape (batch, in) and ``weight`` (out, in), as the float64
    product ``x[:, None, :] * weight`` summed over its contiguous last axis (numpy's pairwise sum, an
    order fixed by ``in``), then the bias added: no BLAS."""
    y = (x[:, None, :] * weight[None, :, :]).sum(axis=-1)
    return y if bias is None else y + bias


def _layers_of(module, where: str) -> list[tuple]:
    """The layers of a torch module (a ``Sequential``, possibly nested, or a single layer) as a list of
    ``("linear", W, b)``, ``("relu",)``, ``("tanh",)``, ``("hardtanh", lo, hi)`` with float64 numpy
    weights; ValueError naming the first layer of another kind (``where`` says which part it is in)."""
    from torch import nn

    if isinstance(module, nn.Sequential):
        out: list[tuple] = []
        for i, child in enumerate(module):
            out += _layers_of(child, f"{where}[{i}]")
        return out
    if isinstance(module, nn.Linear):
        w = module.weight.detach().cpu().numpy().astype(np.float64)
        b = None if module.bias is None else module.bias.detach().cpu().numpy().astype(np.float64)
        return [("linear", np.ascontiguousarray(w), b)]
    if isinstance(module, nn.ReLU):
        return [("relu",)]
    if isinstance(module, nn.Tanh):
        return [("tanh",)]
    if isinstance(module, nn.Identity):
        return []
    if isinstance(module, nn.Hardtanh):  # SB3 clips the gSDE mean with it; exact in float64
        return [("hardtanh", float(module.min_val), float(module.max_val))]
    raise ValueError(f"portable inference does not support the layer {type(module).__name__} ({where}); "
                     "use the torch backend for this model")


def _run_layers(layers: list[tuple], x: np.ndarray) -> np.ndarray:
    """Apply ``_layers_of``'s layer list to the float64 batch ``x``."""
    for layer in layers:
        kind = layer[0]
        if kind == "linear":
            x = _linear(layer[1], layer[2], x)
        elif kind == "relu":
            x = np.maximum(x, 0.0)
        elif kind == "tanh":
            x = portable_tanh(x)
        elif kind == "standardise":  # (x - mean) / std, elementwise: exact IEEE operations
            x = (x - layer[1]) / layer[2]
        else:  # hardtanh
            x = np.clip(x, layer[1], layer[2])
    return x


def _features_layers(extractor, where: str) -> list[tuple]:
    """The layers of a features extractor: none for SB3's ``FlattenExtractor`` (``MlpPolicy``'s), a
    ``("standardise", mean, std)`` step for ``agents.inference.standardise.StandardisingExtractor``;
    ValueError for any other."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from agents.inference.standardise import StandardisingExtractor

    if type(extractor) is FlattenExtractor:
        return []
    if type(extractor) is StandardisingExtractor:
        mean = extractor.mean.detach().cpu().numpy().astype(np.float64)
        std = extractor.std.detach().cpu().numpy().astype(np.float64)
        return [("standardise", mean, std)]
    raise ValueError(f"portable inference supports SB3's FlattenExtractor (MlpPolicy) and StandardisingExtractor "
                     f"only, not the {type(extractor).__name__} features extractor of {where}; use the torch backend")


class PortablePolicy:
    """The deterministic action of an SB3 model's policy (see the module docstring), with SB3's
    ``predict`` signature.

    ``model`` is an SB3 / sb3-contrib algorithm (``PPO.load(...)``) or its ``policy``.  The weights are
    copied once; the model may be freed afterwards.  ``predict`` always returns the deterministic action
    (the mean for PPO / A2C, tanh of the mean for SAC / TQC, the actor's output for TD3): a stochastic
    action is not offered, and ``deterministic=False`` raises ValueError."""

    def __init__(self, model) -> None:
        from gymnasium import spaces
        from stable_baselines3.common.distributions import DiagGaussianDistribution, SquashedDiagGaussianDistribution
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.preprocessing import is_image_space

        policy = getattr(model, "policy", model)
        name = type(policy).__name__
        if "Recurrent" in name or hasattr(policy, "lstm_actor"):
            raise ValueError(f"portable inference does not support recurrent policies ({name}); use the torch backend")
        obs_space, act_space = policy.observation_space, policy.action_space
        if not isinstance(obs_space, spaces.Box):
            raise ValueError(f"portable inference needs a Box observation space, not {obs_space} ({name}); "
                             "use the torch backend")
        if not isinstance(act_space, spaces.Box):
            raise ValueError(f"portable inference needs a Box action space, not {act_space} ({name}); "
                             "use the torch backend")
        if getattr(policy, "use_sde", False):
            raise ValueError(f"portable inference does not support gSDE ({name}); use the torch backend")

        if isinstance(policy, ActorCriticPolicy):
            # ActorCriticPolicy._predict: get_distribution -> pi_features_extractor, mlp_extractor.policy_net,
            # action_net; deterministic DiagGaussian action = its mean
            if type(policy.action_dist) is not DiagGaussianDistribution:
                raise ValueError(f"portable inference supports a diagonal Gaussian action distribution only, not "
                                 f"{type(policy.action_dist).__name__} ({name}); use the torch backend")
            self.layers = (_features_layers(policy.pi_features_extractor, name)
                           + _layers_of(policy.mlp_extractor.policy_net, "mlp_extractor.policy_net")
                           + _layers_of(policy.action_net, "action_net"))
            self.squash = False
        elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
            actor = policy.actor
            features = _features_layers(actor.features_extractor, f"{name}.actor")
            if hasattr(actor, "latent_pi"):
                # SAC / TQC Actor.forward: latent_pi, mu; SquashedDiagGaussian mode = tanh(mean)
                if type(actor.action_dist) is not SquashedDiagGaussianDistribution:
                    raise ValueError(f"portable inference does not support the {type(actor.action_dist).__name__} "
                                     f"action distribution ({name}); use the torch backend")
                self.layers = (features + _layers_of(actor.latent_pi, "actor.latent_pi") + _layers_of(actor.mu, "actor.mu")
                               + [("tanh",)])
            else:
                # TD3 / DDPG Actor.forward: mu (an MLP ending in Tanh)
                self.layers = features + _layers_of(actor.mu, "actor.mu")
            self.squash = True
        else:
            raise ValueError(f"portable inference does not support the policy class {name}; use the torch backend")
        if is_image_space(obs_space, check_channels=False) and getattr(policy, "normalize_images", False):
            raise ValueError(f"portable inference does not support image observations ({name}); use the torch backend")
        if not bool(getattr(policy, "squash_output", self.squash)) == self.squash:
            raise ValueError(f"portable inference: {name} squashes its output unexpectedly; use the torch backend")
        self.observation_space, self.action_space = obs_space, act_space
        self._obs_shape = tuple(obs_space.shape)
        self._act_shape = tuple(act_space.shape)
        self._low = np.asarray(act_space.low, dtype=np.float32)
        self._high = np.asarray(act_space.high, dtype=np.float32)
        self.policy_class = name

    def network_output(self, observations) -> np.ndarray:
        """The actor's float64 output for a batch of observations (shape (n, *obs_shape)), before SB3's
        post-processing: the Gaussian mean (PPO, A2C), tanh of it (SAC, TQC), the actor's tanh (TD3);
        shape (n, action_dim).  The observations are rounded to float32 first, as SB3 does."""
        obs = np.asarray(observations)
        obs = obs.astype(np.float32).astype(np.float64).reshape(obs.shape[0], -1)
        return _run_layers(self.layers, obs)

    def actions(self, observations) -> np.ndarray:
        """The float32 deterministic actions for a batch of observations (shape (n, *obs_shape)): the
        network output rounded to float32, then clipped or unscaled to the action space as SB3 does."""
        out = self.network_output(observations).astype(np.float32).reshape((-1, *self._act_shape))
        if self.squash:  # BasePolicy.unscale_action, in float32 like SB3's numpy arrays
            return self._low + (np.float32(0.5) * (out + np.float32(1.0)) * (self._high - self._low))
        return np.clip(out, self._low, self._high)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: ``(action, state)`` for one observation (action shape ``action_space.shape``)
        or a batch (leading axis kept); ``state`` is passed through."""
        if not deterministic:
            raise ValueError("PortablePolicy gives the deterministic action only; use the torch backend "
                             "for stochastic actions")
        obs = np.asarray(observation)
        single = obs.shape == self._obs_shape
        if not single and obs.shape[1:] != self._obs_shape:
            raise ValueError(f"observation shape {obs.shape} does not match the policy's {self._obs_shape}")
        actions = self.actions(obs[None] if single else obs)
        return (actions[0] if single else actions), state


BACKENDS = ("portable", "torch")
"""How a loaded SB3 model computes its actions: ``portable`` (``PortablePolicy``, the same bits on
every CPU) or ``torch`` (the model's own ``predict``)."""

BACKEND_ENV = "BERRY_POLICY_BACKEND"
"""The environment variable that sets the backend where the caller names none (default ``portable``)."""


def default_backend() -> str:
    """The backend named by ``$BERRY_POLICY_BACKEND``, else ``portable``; ValueError for another name."""
    import os

    return check_backend(os.environ.get(BACKEND_ENV) or "portable")


def check_backend(backend: str) -> str:
    """``backend`` if it is one of ``BACKENDS``, else ValueError."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown policy backend {backend!r}: use one of {list(BACKENDS)}")
    return backend


def is_sb3_model(obj) -> bool:
    """Whether ``obj`` is a stable-baselines3 algorithm or policy (sb3-contrib's included)."""
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.policies import BasePolicy

    return isinstance(obj, (BaseAlgorithm, BasePolicy))


def inference_policy(model, backend: str | None = None):
    """What computes ``model``'s actions with ``backend`` (``default_backend()`` if None): a
    ``PortablePolicy`` of it, or the model itself for ``torch``.  A model the portable path does not
    support (``PortablePolicy`` raises ValueError) falls back to torch with a ``RuntimeWarning``
    naming the reason: its actions may then differ in the last bits from one CPU to another."""
    import warnings

    backend = default_backend() if backend is None else check_backend(backend)
    if backend == "torch":
        return model
    try:
        return PortablePolicy(model)
    except ValueError as exc:
        warnings.warn(f"{exc}; falling back to torch's predict, whose actions can differ between CPUs",
                      RuntimeWarning, stacklevel=2)
        return model
