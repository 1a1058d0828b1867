"""``berry offline`` (agents/training/offline.py): recorded episodes as d3rlpy transitions with the
student's stacked inputs, config checks, and (slow tier, with d3rlpy) a short IQL run whose model
``berry eval`` runs as a ``module:factory`` policy."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from agents.inference import registry
from agents.inference.registry import register_policy
from agents.training import offline
from agents.training.recorded import stacked_episodes

ENV = "berry_env/PickIsolated-v0"
CAMERA = {"obs_mode": "camera"}
POLICY = "agents.inference.d3rlpy_policy:d3rlpy_policy"


class _HoldsStill:
    """A policy that holds the gripper still, fingers open, and never cuts: its episode runs to the
    time limit."""

    def __init__(self, env):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.array([0.0, 0.0, 0.0, 1.0, -1.0], dtype=np.float32), state




@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Datasets of PickIsolated-v0 in camera mode: the oracle's seeds 30-31 and a still gripper's
    seed 40 (a time-limit episode); and the oracle's seed 30 in the default mode."""
    pytest.importorskip("minari")
    from agents.datasets.collect import collect_dataset

    root = tmp_path_factory.mktemp("data")
    return {"oracle": collect_dataset("oracle", ENV, 2, 30, root / "oracle-v0", env_kwargs=CAMERA),
            "still": collect_dataset("test-offline-still", ENV, 1, 40, root / "still-v0", env_kwargs=CAMERA),
            "default": collect_dataset("oracle", ENV, 1, 30, root / "default-v0")}


def _config(tmp_path, datasets, **over):
    cfg = {"datasets": [str(d) for d in datasets], "history": 2, "net_arch": [16, 16], "steps": 200,
           "steps_per_epoch": 100, "batch_size": 32, "eval_episodes": 1, "out_dir": str(tmp_path / "run")}
    cfg.update(over)
    path = tmp_path / "offline.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_the_transitions_are_the_episodes_with_stacked_inputs(recorded):
    data = offline.transitions([str(recorded["oracle"]), str(recorded["still"])], 2)
    episodes = list(stacked_episodes(recorded["oracle"], 2)) + list(stacked_episodes(recorded["still"], 2))
    n = sum(len(e["labels"]) for e in episodes)
    assert data["episodes"] == 3 and data["observations"].shape == (n, 2 * 19) and data["actions"].shape == (n, 5)
    assert np.array_equal(data["observations"], np.concatenate([e["inputs"] for e in episodes]))
    ends = np.cumsum([len(e["labels"]) for e in episodes]) - 1
    done = data["terminals"] + data["timeouts"]
    assert np.array_equal(np.flatnonzero(done), ends)  # each episode ends at its last step, once
    assert data["timeouts"][ends[-1]] == 1.0 and data["terminals"][ends[0]] == 1.0  # the still one timed out
    assert data["success"] == sum(e["meta"]["damage_free_success"] for e in episodes)
    first = episodes[0]
    assert np.array_equal(first["next_inputs"][:-1], first["inputs"][1:])


def test_the_config_takes_the_env_from_the_datasets_and_refuses_a_mix(tmp_path, recorded):
    cfg = offline.load_config(_config(tmp_path, [recorded["oracle"], recorded["still"]]))
    assert cfg["env_id"] == ENV and cfg["env_kwargs"] == CAMERA and cfg["eval_seed"] == 3_000_000
    with pytest.raises(ValueError, match=r"recorded with env_kwargs \{\}"):
        offline.load_config(_config(tmp_path, [recorded["oracle"], recorded["default"]]))
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['epochs'\]"):
        offline.load_config(_config(tmp_path, [recorded["oracle"]], epochs=3))
    with pytest.raises(ValueError, match="expectile must be a number > 0"):
        offline.load_config(_config(tmp_path, [recorded["oracle"]], expectile=0))
    with pytest.raises(ValueError, match="datasets must be a non-empty list"):
        offline.load_config(_config(tmp_path, [], history=2))


def test_a_model_without_its_config_is_refused(tmp_path):
    from agents.inference.d3rlpy_policy import d3rlpy_policy

    (tmp_path / "model.d3").write_bytes(b"")
    with pytest.raises(ValueError, match="has no config.yaml beside it"):
        d3rlpy_policy(None, str(tmp_path / "model.d3"))
    with pytest.raises(ValueError, match="is not a file"):
        d3rlpy_policy(None, str(tmp_path / "nowhere.d3"))


@pytest.mark.slow
def test_a_short_iql_run_gives_a_policy_that_berry_eval_runs(tmp_path, recorded, capsys):
    pytest.importorskip("d3rlpy")
    import gymnasium as gym

    from agents.inference.d3rlpy_policy import d3rlpy_policy
    from berry_cli import cli

    path = _config(tmp_path, [recorded["oracle"], recorded["still"]])
    assert cli.main(["offline", "--config", str(path), "--no-progress"]) == 0
    run = tmp_path / "run"
    result = json.loads((run / "eval.json").read_text())
    assert result["episodes"] == 1 and result["steps"] == 200 and result["seed"] == 3_000_000
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["history"] == 2 and saved["env_kwargs"] == CAMERA and saved["algo"] == "iql"
    model = str(run / "model.d3")
    capsys.readouterr()
    assert cli.main(["eval", "--policy", POLICY, "--policy-options", json.dumps({"model": model}), "--env", ENV,
                     "--env-kwargs", json.dumps(CAMERA), "--episodes", "1", "--seed", "3000000",
                     "--json", str(tmp_path / "eval.json")]) == 0
    again = json.loads((tmp_path / "eval.json").read_text())
    assert again["episodes_detail"][0]["episode_hash"] == result["episodes_detail"][0]["episode_hash"]
    env = gym.make(ENV, **CAMERA)
    try:
        policy = d3rlpy_policy(env, model)
        obs, _ = env.reset(seed=3)
        action, _ = policy.predict(obs)
        assert action.shape == (5,) and np.all(np.abs(action) <= 1.0)
    finally:
        env.close()
    plain = gym.make(ENV)
    try:
        with pytest.raises(ValueError, match="trained on obs_mode='camera'"):
            d3rlpy_policy(plain, model)
    finally:
        plain.close()


@pytest.fixture(autouse=True, scope="module")
def _test_policies():
    """This module's test policies, registered for its tests alone (the registry is as it was
    after them)."""
    saved = dict(registry._FACTORIES)
    register_policy("test-offline-still", _HoldsStill)
    yield
    registry._FACTORIES.clear()
    registry._FACTORIES.update(saved)
