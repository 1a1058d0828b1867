"""The table of algorithms (agents/inference/algorithms.py): names, classes, and loading model zips as the
algorithm that trained them."""

import json
import shutil
import zipfile
from pathlib import Path

import pytest
import yaml

from agents.inference.algorithms import (ALGORITHMS, algorithm_class, algorithm_entry, algorithm_of_zip, load_sb3_model,
                               model_config)

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "agents" / "policies").glob("*.zip"))


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_every_name_resolves_to_its_class(name):
    cls = algorithm_class(name)
    assert cls.__name__.lower() == name
    assert f"{cls.__module__.split('.')[0]}:{cls.__name__}" == ALGORITHMS[name].target
    assert algorithm_class(name.upper()) is cls  # names are case-blind, as in a training config


def test_policy_modules_name_each_algorithms_own_policies():
    """Every algorithm with a ``policy_module`` has its policies there and no other algorithm has;
    those without one use another's (PPO and A2C SB3's common ``ActorCriticPolicy``, DDPG TD3's)."""
    owners = {}
    for name in ALGORITHMS:
        modules = {p.__module__ for p in algorithm_class(name).policy_aliases.values()}
        owners[name] = {n for n, e in ALGORITHMS.items()
                        if e.policy_module and all(m.startswith(e.policy_module) for m in modules)}
    assert owners == {n: ({n} if e.policy_module else {"td3"} if n == "ddpg" else set())
                      for n, e in ALGORITHMS.items()}


def test_a_recurrent_ppo_zip_without_a_config_loads_as_recurrent_ppo(tmp_path):
    """PPO.load would load it too (a PPO holding the recurrent policy)."""
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO

    path = tmp_path / "model.zip"
    RecurrentPPO("MlpLstmPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16,
                 policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]}).save(path)
    assert algorithm_of_zip(str(path)) == "recurrentppo"
    assert type(load_sb3_model(str(path))) is RecurrentPPO


def test_unknown_name_is_an_error_naming_it_and_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown algo 'ppo2'; available: \['a2c', 'ddpg', 'ppo', "):
        algorithm_class("ppo2")
    with pytest.raises(ValueError, match="'TQCX'"):
        algorithm_entry("TQCX")


def test_a_missing_package_says_which_extra_installs_it(monkeypatch):
    import importlib

    real_import = importlib.import_module

    def no_contrib(name, *args, **kwargs):
        if name.split(".")[0] == "sb3_contrib":
            raise ModuleNotFoundError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(importlib, "import_module", no_contrib)
    with pytest.raises(ImportError, match=r"sb3-contrib's TQC.*install the zoo extra"):
        algorithm_class("tqc")
    assert algorithm_class("ppo").__name__ == "PPO"


def test_rl_zoo3_names_are_rl_zoo3s():
    from rl_zoo3.utils import ALGOS

    for name, entry in ALGORITHMS.items():
        assert ALGOS[entry.zoo_name] is algorithm_class(name), name


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_zips_load_as_the_algorithm_their_config_names(path):
    config = yaml.safe_load(path.with_suffix(".yaml").read_text())
    assert model_config(str(path)) == config
    assert algorithm_of_zip(str(path)) == config["algo"]
    model = load_sb3_model(str(path))
    assert type(model) is algorithm_class(config["algo"])


def test_tqc_zip_loads_as_tqc():
    from sb3_contrib import TQC

    assert type(load_sb3_model(str(ROOT / "tests" / "data" / "policies" / "tqc_dense_residual.zip"))) is TQC


def test_without_a_config_the_policy_module_tells_the_algorithm(tmp_path):
    """A zip with no config beside it: TQC by its policy class's module (SAC would load it too, as a
    SAC holding a TQC policy); PPO's policy is SB3's common one, so PPO is found by trying."""
    from sb3_contrib import TQC
    from stable_baselines3 import PPO

    for name, cls, algo in (("tqc_dense_residual", TQC, "tqc"), ("ppo_dense_residual", PPO, None)):
        lone = tmp_path / name / "model.zip"
        lone.parent.mkdir()
        shutil.copy(ROOT / "tests" / "data" / "policies" / f"{name}.zip", lone)
        assert model_config(str(lone)) == {}
        assert algorithm_of_zip(str(lone)) == algo
        assert type(load_sb3_model(str(lone))) is cls
        assert type(load_sb3_model(str(lone)[:-4])) is cls  # the path without .zip, as SB3 takes it


def test_the_config_beside_the_zip_wins_over_the_policy_module(tmp_path):
    from stable_baselines3 import SAC

    zip_path = tmp_path / "model.zip"
    shutil.copy(ROOT / "tests" / "data" / "policies" / "tqc_dense_residual.zip", zip_path)
    (tmp_path / "model.yaml").write_text(yaml.safe_dump({"algo": "SAC"}))
    assert algorithm_of_zip(str(zip_path)) == "sac"  # lower case
    with zipfile.ZipFile(zip_path) as z:
        module = json.loads(z.read("data"))["policy_class"]["__module__"]
    assert module.startswith(ALGORITHMS["tqc"].policy_module)
    assert type(load_sb3_model(str(zip_path))) is SAC  # as the config says, though the policy is TQC's


def test_a_run_folders_config_is_found_for_best_and_checkpoints(tmp_path):
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"algo": "tqc", "residual": True}))
    for rel in ("model.zip", "best/best_model.zip", "checkpoints/model_100_steps.zip"):
        assert model_config(str(tmp_path / rel)) == {"algo": "tqc", "residual": True}, rel
    assert model_config(str(tmp_path / "elsewhere" / "deeper" / "model.zip")) == {}


def test_a_file_that_is_no_model_zip_is_a_clear_error(tmp_path):
    bad = tmp_path / "not_a_model.zip"
    bad.write_bytes(b"not a zip")
    assert algorithm_of_zip(str(bad)) is None
    with pytest.raises(ValueError, match=r"not a stable-baselines3 model zip .*PPO: .*TQC: "):
        load_sb3_model(str(bad))
