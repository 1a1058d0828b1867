"""The portable inference path (agents/inference/portable.py): agreement with torch's predict, the same
bits whatever kernels torch, MKL, OpenBLAS, numpy and glibc would pick, and the unsupported policies."""

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from agents.inference.algorithms import load_sb3_model
from agents.inference.registry import make_policy
from agents.inference.portable import PortablePolicy, inference_policy, portable_tanh
from agents.inference.residual import N_PHASES, ResidualAgent

ROOT = Path(__file__).resolve().parent.parent
RESIDUAL_POLICIES = ("ppo_dense_residual", "tqc_dense_residual")
TOLERANCE = 1e-6
"""Largest absolute difference allowed between the portable and torch's actions (in [-1, 1]): float32
rounding of sums taken in another order is a few 1e-8 to 1.2e-7 (one ulp near 1)."""

# SHA-256 of PortablePolicy.actions (float32) and of PortablePolicy.network_output (float64, before the
# rounding to float32, which hides most last-bit differences) on fixed_observations, per residual test policy (tests/data/policies/).
# A retrained policy changes them; nothing else may.
GOLDEN = {
    "ppo_dense_residual": ["9ec4bc56dfb31c973a74bcb742b8badae0ee742058cdda700b44fb88a5eefb1f", "5dc07d02b60c066aa38be300ee73a44090a1571df31030d6a646210bd81c233f"],
    "tqc_dense_residual": ["7ae30c8a3deb51cc3674a0c2f946b5d1e5a0b934b7406ed21f6e8f2262d0ebce", "3acac43b2679d2c2f14378fec750e42190536212508c4cc96c2b631b5918c0af"],
}

VARIANTS = [  # settings that change torch's, MKL's, OpenBLAS's, numpy's or glibc's kernels (this process: none)
    {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE", "OMP_NUM_THREADS": "1",
     "OPENBLAS_CORETYPE": "Prescott", "NPY_DISABLE_CPU_FEATURES": "X86_V3", "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA"},
    {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AUTO", "OMP_NUM_THREADS": "2", "OPENBLAS_CORETYPE": "Haswell"},
]


def fixed_observations(space: spaces.Box, n: int = 2000) -> np.ndarray:
    """``n`` float32 observations of a residual policy, fixed by seed 0: the env part uniform in the
    space's bounds, the controller's phase one-hot, its proposed action uniform in [-1, 1]."""
    rng = np.random.default_rng(0)
    obs = rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(np.float32)
    env_dims = space.shape[0] - N_PHASES - 5
    obs[:, env_dims:env_dims + N_PHASES] = np.eye(N_PHASES, dtype=np.float32)[rng.integers(0, N_PHASES, n)]
    return obs


def _hash(values: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(values).tobytes()).hexdigest()


def _shipped(name):
    return load_sb3_model(str(ROOT / "tests" / "data" / "policies" / f"{name}.zip"))


@pytest.mark.parametrize("name", RESIDUAL_POLICIES)
def test_shipped_policy_agrees_with_torch_and_matches_its_golden_hash(name):
    model = _shipped(name)
    portable = PortablePolicy(model)
    obs = fixed_observations(model.observation_space)
    torch_actions = np.stack([model.predict(o, deterministic=True)[0] for o in obs[:500]])
    actions = portable.actions(obs)
    assert actions.dtype == np.float32 and actions.shape == (len(obs), 3)
    assert np.abs(actions[:500].astype(np.float64) - torch_actions).max() <= TOLERANCE
    batched, _ = portable.predict(obs[:500])
    one_by_one = np.stack([portable.predict(o)[0] for o in obs[:500]])
    np.testing.assert_array_equal(batched, one_by_one)  # a batch gives each observation's own bits
    assert [_hash(actions), _hash(portable.network_output(obs))] == GOLDEN[name]


_CHILD = """
import hashlib, json, sys
import numpy as np
from sb3_contrib import TQC
from stable_baselines3 import PPO
from agents.inference.portable import PortablePolicy
out = {}
for name, algo in (("ppo_dense_residual", PPO), ("tqc_dense_residual", TQC)):
    model = algo.load(f"tests/data/policies/{name}.zip", device="cpu")
    policy, obs = PortablePolicy(model), np.load(sys.argv[1] + f"/{name}.npy")
    out[name] = [hashlib.sha256(a.tobytes()).hexdigest() for a in (policy.actions(obs), policy.network_output(obs))]
print(json.dumps(out))
"""


@pytest.mark.slow
def test_portable_actions_are_the_same_bits_under_every_kernel_choice(tmp_path):
    """Separate processes with the settings of ``VARIANTS`` give the golden hashes."""
    for name in RESIDUAL_POLICIES:
        np.save(tmp_path / f"{name}.npy", fixed_observations(_shipped(name).observation_space))
    procs = []
    for extra in VARIANTS:
        env = {k: v for k, v in os.environ.items() if k not in
               ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "OMP_NUM_THREADS", "OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES",
                "GLIBC_TUNABLES")}
        env.update(extra, PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""))
        procs.append(subprocess.Popen([sys.executable, "-c", _CHILD, str(tmp_path)], env=env, cwd=ROOT,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for extra, proc in zip(VARIANTS, procs):
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, (extra, err[-2000:])
        assert json.loads(out.strip().splitlines()[-1]) == GOLDEN, extra


def test_portable_tanh_is_libm_tanh_to_4_ulp():
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-25, 25, 20000), rng.normal(0, 0.3, 20000), rng.normal(0, 1e-6, 1000),
                        [0.0, 0.55, 22.0, 1e-300]])
    x = np.concatenate([x, -x])
    ref = np.array([math.tanh(v) for v in x])
    got = portable_tanh(x)
    nz = ref != 0
    assert (np.abs(got[nz] - ref[nz]) <= 4 * np.spacing(np.abs(ref[nz]))).all()
    assert np.array_equal(np.signbit(got), np.signbit(x))
    assert portable_tanh(np.array([np.inf]))[0] == 1.0 and np.isnan(portable_tanh(np.array([np.nan]))[0])


def _box_spaces():
    obs = spaces.Box(-2.0, 2.0, shape=(7,), dtype=np.float32)
    act = spaces.Box(np.array([-2.0, 0.0, -1.0], dtype=np.float32), np.array([1.0, 3.0, 1.0], dtype=np.float32))
    return obs, act


def _policies():
    """Freshly initialised policies of each supported kind, on an asymmetric action space."""
    from sb3_contrib.tqc.policies import TQCPolicy
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy
    from torch import nn

    from agents.inference.standardise import StandardisingExtractor, set_statistics

    obs, act = _box_spaces()
    lr = lambda _: 3e-4
    kinds = {
        "ppo_tanh": ActorCriticPolicy(obs, act, lr, net_arch=[16, 16], ortho_init=False),
        "a2c_relu_split": ActorCriticPolicy(obs, act, lr, net_arch={"pi": [32], "vf": [8]}, activation_fn=nn.ReLU,
                                            ortho_init=False),
        "sac": SACPolicy(obs, act, lr, net_arch=[16, 16]),
        "tqc": TQCPolicy(obs, act, lr, net_arch=[16, 16]),
        "td3": TD3Policy(obs, act, lr, net_arch=[16, 16]),
    }
    standardised = {
        "ppo_standardised": ActorCriticPolicy(obs, act, lr, net_arch=[16, 16], ortho_init=False,
                                              features_extractor_class=StandardisingExtractor),
        "sac_standardised": SACPolicy(obs, act, lr, net_arch=[16, 16], features_extractor_class=StandardisingExtractor),
    }
    data = np.random.default_rng(5).normal([0.3, -0.2, 0.0, 1.0, 0.01, 0.0, 0.5], [1.5, 2.0, 2.5, 1.5, 2.0, 1.5, 2.0],
                                           size=(200, 7))
    for policy in standardised.values():  # inputs kept of the raw ones' size: a small spread scales up torch's float32 rounding
        extractors = {id(m): m for m in policy.modules() if isinstance(m, StandardisingExtractor)}
        for extractor in extractors.values():
            set_statistics(extractor, data)
    return {**kinds, **standardised}


def test_each_supported_policy_kind_agrees_with_torch():
    import torch

    torch.manual_seed(0)
    rng = np.random.default_rng(2)
    _, act_space = _box_spaces()
    obs = rng.uniform(-3, 3, size=(300, 7))  # float64 and outside the bounds: SB3 casts, never clips
    for kind, policy in _policies().items():
        with torch.no_grad():  # make the means large enough for PPO's clip to act
            for p in policy.parameters():
                p.mul_(3.0)
        want = policy.predict(obs, deterministic=True)[0]
        got, _ = PortablePolicy(policy).predict(obs)
        assert got.dtype == np.float32 and got.shape == want.shape, kind
        assert np.abs(got.astype(np.float64) - want).max() <= 4 * TOLERANCE, kind
        assert (got >= act_space.low).all() and (got <= act_space.high).all(), kind


def test_unsupported_policies_raise_a_value_error_naming_why():
    import torch
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
    from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy

    lr = lambda _: 3e-4
    image = spaces.Box(0, 255, shape=(3, 36, 36), dtype=np.uint8)
    box, act = _box_spaces()
    cnn = ActorCriticCnnPolicy(image, act, lr)
    with pytest.raises(ValueError, match="NatureCNN"):
        PortablePolicy(cnn)
    with pytest.raises(ValueError, match="recurrent"):
        PortablePolicy(RecurrentActorCriticPolicy(box, act, lr))
    with pytest.raises(ValueError, match="Box action space"):
        PortablePolicy(ActorCriticPolicy(box, spaces.Discrete(3), lr))
    with pytest.raises(ValueError, match="LeakyReLU"):
        PortablePolicy(ActorCriticPolicy(box, act, lr, activation_fn=torch.nn.LeakyReLU))
    with pytest.raises(ValueError, match="gSDE"):
        PortablePolicy(ActorCriticPolicy(box, act, lr, use_sde=True))
    with pytest.warns(RuntimeWarning, match="falling back to torch"):
        assert inference_policy(cnn) is cnn
    with pytest.raises(ValueError, match="deterministic"):
        PortablePolicy(ActorCriticPolicy(box, act, lr)).predict(np.zeros(7), deterministic=False)


def test_make_policy_is_portable_by_default_and_torch_on_request(monkeypatch):
    env = gym.make("berry_env/PickDense-v0")
    path = str(ROOT / "tests" / "data" / "policies" / "tqc_dense_residual.zip")
    try:
        monkeypatch.delenv("BERRY_POLICY_BACKEND", raising=False)
        agent = make_policy(path, env)
        assert isinstance(agent, ResidualAgent) and isinstance(agent.model, PortablePolicy)
        torch_agent = make_policy(path, env, backend="torch")
        assert type(torch_agent.model).__name__ == "TQC"
        monkeypatch.setenv("BERRY_POLICY_BACKEND", "torch")
        assert type(make_policy(path, env).model).__name__ == "TQC"
        with pytest.raises(ValueError, match="unknown policy backend 'jax'"):
            make_policy(path, env, backend="jax")
    finally:
        env.close()


def test_the_standardising_extractor_uses_the_datas_mean_and_spread_floored_and_saves_them(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from agents.inference.standardise import MIN_STD, StandardisingExtractor, set_statistics

    obs, act = _box_spaces()
    env = gym.make("Pendulum-v1")
    model = PPO("MlpPolicy", env, policy_kwargs={"features_extractor_class": StandardisingExtractor}, device="cpu")
    data = np.random.default_rng(1).normal([1.0, -2.0, 0.5], [0.2, 3.0, 0.0], size=(500, 3))
    mean, std = set_statistics(model.policy.features_extractor, data)
    assert np.allclose(mean, data.mean(axis=0), atol=1e-6) and np.allclose(std[:2], data.std(axis=0)[:2], rtol=1e-6)
    assert std[2] == np.float32(MIN_STD)  # a constant input is divided by the floor, not by zero
    x = torch.as_tensor(data[:4], dtype=torch.float32)
    assert torch.allclose(model.policy.features_extractor(x), (x - torch.as_tensor(mean)) / torch.as_tensor(std))
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", device="cpu")
    assert np.array_equal(loaded.policy.features_extractor.mean.numpy(), mean)
    assert np.array_equal(loaded.policy.features_extractor.std.numpy(), std)
    want = loaded.predict(data[:50], deterministic=True)[0]
    got = PortablePolicy(loaded).predict(data[:50])[0]
    assert np.abs(got.astype(np.float64) - want).max() <= TOLERANCE
