"""Training with RLlib (``agents.training.rllib``): a short PPO run through ``berry train`` with its
checkpoint, a resumed run that goes on from its step count, and the checkpoint's policy evaluated
by the project's evaluator."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

# under pytest-xdist (``-n``, ``--dist loadgroup``) one worker runs this file's tests: RLlib starts
# a local Ray cluster, which the Ray tests' ``ray stop --force`` would end
pytestmark = pytest.mark.xdist_group("ray")

# skipped without RLlib, found without importing it (its import takes seconds, which every
# pytest-xdist worker would spend collecting this file; the tests that run it import it)
if importlib.util.find_spec("ray") is None or importlib.util.find_spec("ray.rllib") is None:
    pytest.skip("needs RLlib (the rllib extra)", allow_module_level=True)

from agents.inference.rllib_policy import RLlibPolicy  # noqa: E402
from agents.training.rllib import load_config  # noqa: E402
from agents.training.train import main as berry_train  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _small_config(tmp_path: Path) -> Path:
    cfg = yaml.safe_load((ROOT / "configs" / "rllib" / "ppo_isolated.yaml").read_text())
    cfg["num_env_runners"] = 1
    cfg["ray"] = "local"
    cfg["hyperparams"].update(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
    cfg["out_dir"] = str(tmp_path / "run")
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_the_shipped_config_loads():
    cfg = load_config(ROOT / "configs" / "rllib" / "ppo_isolated.yaml")
    assert cfg["backend"] == "rllib" and cfg["env_id"] == "berry_env/PickIsolated-v0" and cfg["num_env_runners"] == 2


def test_bad_configs_name_what_is_wrong(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("backend: rllib\nalgo: sac\nenv_id: x\nseed: 0\ntotal_timesteps: 10\n")
    with pytest.raises(ValueError, match="trains 'ppo'"):
        load_config(path)
    path.write_text("backend: rllib\nalgo: ppo\nenv_id: x\nseed: 0\ntotal_timesteps: 10\nlr: 1\n")
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['lr'\]"):
        load_config(path)


@pytest.mark.slow
def test_berry_train_runs_rllib_checkpoints_resumes_and_the_policy_plays(tmp_path):
    config = _small_config(tmp_path)
    run = tmp_path / "run"
    assert berry_train(["--config", str(config), "--total-timesteps", "200", "--no-progress"]) == 0
    assert (run / "checkpoint").is_dir() and (run / "config.yaml").is_file()
    assert berry_train(["--config", str(config), "--total-timesteps", "400", "--resume", str(run / "checkpoint"),
                        "--no-progress"]) == 0
    rows = list(csv.DictReader((run / "progress.csv").open()))
    assert [int(r["iteration"]) for r in rows] == [1, 2]  # the resumed run goes on from iteration 1 ...
    assert [int(r["env_steps"]) for r in rows] == [200, 400]  # ... and from its 200 env steps
    assert all(float(r["env_steps_per_s"]) > 0 for r in rows)
    env = gym.make("berry_env/PickIsolated-v0")
    try:
        policy = RLlibPolicy(env, run / "checkpoint")
        obs, _ = env.reset(seed=7)
        action, _ = policy.predict(obs)
        assert action.shape == env.action_space.shape and env.action_space.contains(action)
        again, _ = policy.predict(obs)
        assert (action == again).all()  # deterministic
    finally:
        env.close()
    # the evaluator (and berry eval --policy) takes the checkpoint folder by path
    from agents.evaluation import evaluate

    result = evaluate(str(run / "checkpoint"), "berry_env/PickIsolated-v0", 2, seed=900_000)
    assert result["episodes"] == 2
    # sampled actions, seeded per episode: the same records again, and other actions than the mean's
    sampled = [evaluate(str(run / "checkpoint"), "berry_env/PickIsolated-v0", 2, seed=900_000,
                        policy_options={"sample": True})["episodes_detail"] for _ in range(2)]
    assert sampled[0] == sampled[1]
    assert [e["episode_hash"] for e in sampled[0]] != [e["episode_hash"] for e in result["episodes_detail"]]


@pytest.mark.slow
def test_the_committed_rllib_policy_picks_isolated_berries():
    """The committed checkpoint (tests/data/policies/, docs/cluster.md): sampled as RLlib trains and evaluates it, it
    picked 197 of the 200 held-out episodes of seeds 2,000,000+, 19 of the first 20."""
    from agents.evaluation import evaluate

    checkpoint = ROOT / "tests" / "data" / "policies" / "rllib_ppo_isolated" / "checkpoint"
    result = evaluate(str(checkpoint), "berry_env/PickIsolated-v0", 20, seed=2_000_000,
                      policy_options={"sample": True})
    assert sum(e["success"] for e in result["episodes_detail"]) >= 18
