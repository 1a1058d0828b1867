"""Training, resuming, rl-zoo3, the shipped policies and the benchmark."""

import math
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import berry_env  # noqa: F401
from agents.evaluation import evaluate, run_episode
from agents.inference.registry import make_policy
from agents.inference.residual import ResidualAgent, ResidualWrapper

ROOT = Path(__file__).resolve().parent.parent


def _smoke_config(tmp_path, **extra):
    cfg = {
        "algo": "ppo", "env_id": "berry_env/PickIsolated-v0", "n_envs": 2, "vec_env": "subproc", "seed": 1,
        "eval_seed": 900000, "eval_episodes": 2, "eval_freq": 1000, "checkpoint_freq": 1000,
        "total_timesteps": 2048, "residual": True, "residual_scale": 0.3,
        "policy_kwargs": {"net_arch": [32, 32]}, "hyperparams": {"n_steps": 256, "batch_size": 128, "n_epochs": 2},
        "out_dir": str(tmp_path / "run"),
    }
    cfg.update(extra)
    path = tmp_path / "smoke.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.slow
def test_training_smoke_saves_loads_evaluates_and_resumes(tmp_path):
    from agents.training.train import load_config, train

    cfg = load_config(_smoke_config(tmp_path))
    run = train(cfg, progress_bar=False)
    for name in ("model.zip", "config.yaml", "best/best_model.zip", "eval/evaluations.npz", "training.json"):
        assert (run / name).is_file(), name
    assert list((run / "checkpoints").glob("model_*_steps.zip"))
    assert list((run / "tb").iterdir()) and list((run / "monitor").glob("*.monitor.csv"))
    evals = np.load(run / "eval" / "evaluations.npz")
    assert "successes" in evals.files  # EvalCallback logged is_success
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["seed"] == 1 and saved["hyperparams"]["n_steps"] == 256
    result = evaluate(str(run / "model.zip"), "berry_env/PickIsolated-v0", 2, seed=7)
    assert result["episodes"] == 2
    # resume from the last checkpoint
    ckpt = sorted((run / "checkpoints").glob("model_*_steps.zip"))[-1]
    cfg2 = dict(cfg, out_dir=str(tmp_path / "resumed"), total_timesteps=1024)
    from stable_baselines3 import PPO

    resumed = train(cfg2, resume=str(ckpt), progress_bar=False)
    before = PPO.load(ckpt).num_timesteps
    assert PPO.load(resumed / "model.zip").num_timesteps >= before + 1024


@pytest.mark.slow
def test_fine_tuning_starts_from_the_student_and_keeps_its_actor_through_the_warm_up(tmp_path):
    """``init_from`` + ``history``: PPO on the student's stacked input starts from its actor (and
    input standardisation), with ``init_log_std``; while ``value_warmup_steps`` last only the value
    network learns; the run's model loads as a policy on its last ``history`` observations."""
    import torch
    from stable_baselines3 import PPO

    from agents.training import distill
    from agents.inference.registry import make_policy
    from agents.training.train import load_config, train

    dcfg = {"env_id": "berry_env/PickIsolated-v0", "env_kwargs": {"obs_mode": "camera"}, "teacher": "oracle",
            "history": 3, "net_arch": [16, 16], "rounds": 1, "episodes_per_round": 2, "eval_episodes": 1,
            "eval_workers": 1, "epochs": 2, "seed": 7, "out_dir": str(tmp_path / "student")}
    (tmp_path / "d.yaml").write_text(yaml.safe_dump(dcfg))
    student_dir = distill.distill(distill.load_config(tmp_path / "d.yaml"), progress_bar=False, log=lambda *_: None)
    student = PPO.load(student_dir / "model.zip", device="cpu")
    path = _smoke_config(tmp_path, env_kwargs={"obs_mode": "camera"}, residual=False, n_envs=1, vec_env="dummy",
                         history=3, init_from=str(student_dir / "model.zip"), init_log_std=-2.0,
                         value_warmup_steps=1024, total_timesteps=512, eval_freq=10_000, checkpoint_freq=10_000,
                         policy_kwargs={}, hyperparams={"n_steps": 128, "batch_size": 64, "n_epochs": 2})
    run = train(load_config(path), progress_bar=False)
    tuned = PPO.load(run / "model.zip", device="cpu")
    before, after = student.policy.state_dict(), tuned.policy.state_dict()
    for key, value in before.items():
        if key.startswith(("mlp_extractor.policy_net", "action_net", "features_extractor")):
            assert torch.equal(after[key], value), key  # frozen through the warm-up; the statistics kept
    assert torch.all(after["log_std"] == -2.0)
    assert tuned._n_updates >= 4 * 2  # 4 rollouts of 128 steps, 2 epochs each: the value network was trained
    env = gym.make("berry_env/PickIsolated-v0", obs_mode="camera")
    try:
        policy = make_policy(str(run / "model.zip"), env)
        assert policy.history == 3
        obs, _ = env.reset(seed=0)
        assert env.action_space.contains(policy.predict(obs)[0])
    finally:
        env.close()
    with pytest.raises(ValueError, match="init_from .* needs algo: ppo"):
        load_config(_smoke_config(tmp_path, algo="sac", init_from="x.zip"))


def test_the_smallest_training_run_saves_evaluates_and_resumes(tmp_path):
    """The smallest case of the training smoke above: one env in the main process, 128 steps."""
    from stable_baselines3 import PPO

    from agents.training.train import load_config, train

    cfg = load_config(_smoke_config(tmp_path, n_envs=1, vec_env="dummy", total_timesteps=128, eval_freq=64,
                                    eval_episodes=1, checkpoint_freq=64,
                                    hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1}))
    run = train(cfg, progress_bar=False)
    for name in ("model.zip", "config.yaml", "best/best_model.zip", "eval/evaluations.npz"):
        assert (run / name).is_file(), name
    assert evaluate(str(run / "model.zip"), "berry_env/PickIsolated-v0", 1, seed=7)["episodes"] == 1
    ckpt = sorted((run / "checkpoints").glob("model_*_steps.zip"))[-1]
    resumed = train(dict(cfg, out_dir=str(tmp_path / "resumed"), total_timesteps=64), resume=str(ckpt),
                    progress_bar=False)
    assert PPO.load(resumed / "model.zip").num_timesteps >= PPO.load(ckpt).num_timesteps + 64


@pytest.mark.slow
def test_off_policy_training_smoke_with_the_tqc_config(tmp_path):
    """The TQC config (sb3-contrib) trains, saves, loads as TQC and evaluates (cut down: a few hundred
    steps on PickIsolated-v0)."""
    from sb3_contrib import TQC

    from agents.inference.algorithms import load_sb3_model
    from agents.training.train import load_config, train

    shipped = yaml.safe_load((ROOT / "configs" / "train" / "tqc_dense_residual.yaml").read_text())
    assert shipped["algo"] == "tqc" and shipped["residual"]
    shipped.update(env_id="berry_env/PickIsolated-v0", total_timesteps=600, eval_freq=400, eval_episodes=1,
                   checkpoint_freq=400, out_dir=str(tmp_path / "run"), policy_kwargs={"net_arch": [32, 32]})
    shipped["hyperparams"].update(buffer_size=1000, learning_starts=200, batch_size=32)
    path = tmp_path / "tqc.yaml"
    path.write_text(yaml.safe_dump(shipped))
    run = train(load_config(path), progress_bar=False)
    assert (run / "model.zip").is_file() and (run / "best" / "best_model.zip").is_file()
    model = load_sb3_model(str(run / "model.zip"))
    assert isinstance(model, TQC) and model.num_timesteps >= 600
    result = evaluate(str(run / "model.zip"), "berry_env/PickIsolated-v0", 1, seed=7)
    assert result["episodes"] == 1
    # a resume from a checkpoint continues with the replay buffer saved beside it
    from agents.training.train import replay_buffer_path

    ckpt = sorted((run / "checkpoints").glob("model_*_steps.zip"))[-1]
    saved = TQC.load(ckpt)
    saved.load_replay_buffer(replay_buffer_path(ckpt))
    n_saved = saved.replay_buffer.size()
    assert n_saved > 0
    from stable_baselines3.common.callbacks import BaseCallback

    class BufferAtStart(BaseCallback):
        def _on_training_start(self):
            self.rows = self.model.replay_buffer.size()

        def _on_step(self):
            return True

    for source, expected in ((ckpt, n_saved), (run / "best" / "best_model.zip", 0)):  # the best model has none
        seen = BufferAtStart()
        cfg2 = dict(load_config(path), out_dir=str(tmp_path / f"resumed_{expected}"), total_timesteps=200)
        resumed = train(cfg2, resume=str(source), progress_bar=False, callbacks=[seen])
        assert (resumed / "model.zip").is_file() and seen.rows == expected, (source, seen.rows)


def test_training_config_errors_name_the_key(tmp_path):
    from agents.training.train import load_config

    with pytest.raises(ValueError, match=r"unknown key\(s\) \['learning_rat'\]"):
        load_config(_smoke_config(tmp_path, learning_rat=0.1))
    with pytest.raises(ValueError, match="residual_base must be one of .*'paper'"):
        load_config(_smoke_config(tmp_path, residual_base="paper"))


def test_residual_wrapper_and_agent_act_alike():
    env = ResidualWrapper(gym.make("berry_env/PickIsolated-v0"), scale=0.3)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs) and env.action_space.shape == (3,)

    class Zero:
        def predict(self, o, deterministic=True):
            return np.zeros(3, dtype=np.float32), None

    plain = gym.make("berry_env/PickIsolated-v0")
    agent = ResidualAgent(Zero(), plain, 0.3)
    o2, _ = plain.reset(seed=3)
    for _ in range(30):
        a_agent, _ = agent.predict(o2)
        obs, _, term, _, _ = env.step(np.zeros(3))
        o2, _, term2, _, _ = plain.step(a_agent)
        np.testing.assert_array_equal(obs[:13], o2)
        if term:
            break
    with pytest.raises(ValueError, match="residual action"):
        env.step(np.array([np.nan, 0, 0]))


def test_residual_on_the_oracle_with_no_correction_is_the_oracle():
    """``residual_base="oracle"``: the wrapper's observation is the env's, the oracle's three flags
    and the oracle's action; with no correction every action sent is the oracle's, so the episode
    is the oracle's, bit for bit."""
    from baselines.oracle import OraclePolicy

    env = ResidualWrapper(gym.make("berry_env/PickDense-v0", obs_mode="privileged"), scale=0.2, base="oracle")
    plain = gym.make("berry_env/PickDense-v0", obs_mode="privileged")
    oracle = OraclePolicy(plain)
    obs, _ = env.reset(seed=3_000_005)
    o2, _ = plain.reset(seed=3_000_005)
    assert env.observation_space.shape == (o2.size + 3 + 5,) and env.observation_space.contains(obs)
    flags_seen = set()
    for _ in range(300):
        action, _ = oracle.predict(o2)
        np.testing.assert_array_equal(obs[o2.size + 3:], action)  # the oracle's proposal
        flags_seen.add(tuple(obs[o2.size:o2.size + 3]))
        obs, _, term, trunc, info = env.step(np.zeros(3))
        o2, _, term2, trunc2, info2 = plain.step(action)
        np.testing.assert_array_equal(obs[:o2.size], o2)
        assert (term, trunc) == (term2, trunc2)
        if term or trunc:
            break
    assert info["is_success"] == info2["is_success"] is True
    assert (0.0, 0.0, 0.0) in flags_seen and (1.0, 0.0, 1.0) in flags_seen  # closed rise, then closing


def test_a_residual_model_on_the_oracle_loads_as_a_residual_agent_on_the_oracle(tmp_path):
    """``residual_base: oracle`` trains in the wrapper on the oracle, is saved with it in its config,
    and ``make_policy`` of the model runs it on the oracle: each action is the oracle's plus the
    model's scaled correction (motion only)."""
    from agents.inference.residual import OracleBase, combine
    from agents.training.train import load_config, train

    cfg = load_config(_smoke_config(tmp_path, env_id="berry_env/PickDense-v0", env_kwargs={"obs_mode": "privileged"},
                                    residual_base="oracle", residual_scale=0.2, n_envs=1, vec_env="dummy",
                                    total_timesteps=256, eval_freq=10_000, checkpoint_freq=10_000,
                                    hyperparams={"n_steps": 128, "batch_size": 64, "n_epochs": 1}))
    run = train(cfg, progress_bar=False)
    assert yaml.safe_load((run / "config.yaml").read_text())["residual_base"] == "oracle"
    env = gym.make("berry_env/PickDense-v0", obs_mode="privileged")
    agent = make_policy(str(run / "model.zip"), env)
    assert isinstance(agent, ResidualAgent) and isinstance(agent.base, OracleBase)
    twin = gym.make("berry_env/PickDense-v0", obs_mode="privileged")
    oracle_of_twin = OracleBase(twin)
    obs, _ = env.reset(seed=11)
    twin.reset(seed=11)
    for _ in range(20):
        action, _ = agent.predict(obs)
        base_action, features = oracle_of_twin.propose(obs)
        correction, _ = agent.model.predict(np.concatenate([obs, features, base_action]), deterministic=True)
        np.testing.assert_array_equal(action, combine(base_action, correction, 0.2))
        np.testing.assert_array_equal(action[3:], base_action[3:])
        obs, _, term, trunc, _ = env.step(action)
        twin.step(action)
        if term or trunc:
            break


def test_gated_residual_starts_at_the_oracles_first_backoff():
    """``gate="after_backoff"``: the wrapper plays the oracle alone until it first backs off,
    skipping the episodes that end before (seed 2,100,000's has no back-off), so the agent's first
    observation shows the oracle backing off; with ``opening`` the correction has four actions, the
    fourth added to the oracle's opening."""
    from agents.inference.residual import combine

    env = ResidualWrapper(gym.make("berry_env/PickDense-v0", obs_mode="privileged"), scale=0.3, base="oracle",
                          gate="after_backoff", opening=True)
    n = env.env.observation_space.shape[0]
    assert env.action_space.shape == (4,)
    obs, _ = env.reset(seed=2_100_000)
    assert env.skipped_episodes >= 1
    assert obs[n + 1] == 1.0  # the oracle's "backing off" flag
    base_action = obs[n + 3:]
    np.testing.assert_array_equal(combine(base_action, np.array([0.0, 0.0, 0.0, 1.0]), 0.3, 4)[3],
                                  np.float32(np.clip(base_action[3] + np.float32(0.3), -1.0, 1.0)))
    with pytest.raises(ValueError, match="residual action must be 4"):
        env.step(np.zeros(3))


def test_gated_residual_agent_is_the_oracle_until_its_first_backoff():
    """A gated ``ResidualAgent`` (random corrections) plays an episode without a back-off (seed
    2,100,001) as the oracle does, bit for bit, and is asked for a correction only from the oracle's
    first back-off of an episode that has one (seed 2,100,023)."""
    from baselines.oracle import OraclePolicy

    class Random:
        def __init__(self):
            self.rng, self.seen = np.random.default_rng(0), []

        def predict(self, obs, deterministic=True):
            self.seen.append(np.array(obs))
            return self.rng.uniform(-1.0, 1.0, 4).astype(np.float32), None

    env = gym.make("berry_env/PickDense-v0", obs_mode="privileged", camera_model="ideal")  # the seeds' episodes
    n = env.observation_space.shape[0]
    model = Random()
    agent = ResidualAgent(model, env, 0.3, base="oracle", gate="after_backoff", opening=True)
    oracle = OraclePolicy(env)
    quiet, agent_quiet = run_episode(env, oracle, 2_100_001), run_episode(env, agent, 2_100_001)
    assert agent_quiet["episode_hash"] == quiet["episode_hash"] and not model.seen
    backing, agent_backing = run_episode(env, oracle, 2_100_023), run_episode(env, agent, 2_100_023)
    assert agent_backing["episode_hash"] != backing["episode_hash"]
    assert model.seen[0][n + 1] == 1.0 and 0 < len(model.seen) < agent_backing["steps"]


def test_residual_gate_and_opening_are_checked(tmp_path):
    from agents.training.train import load_config

    with pytest.raises(ValueError, match="residual gate must be one of .*'sometimes'"):
        ResidualWrapper(gym.make("berry_env/PickIsolated-v0"), scale=0.2, base="oracle", gate="sometimes")
    with pytest.raises(ValueError, match="'after_backoff' needs residual base 'oracle', got 'controller'"):
        ResidualAgent(None, gym.make("berry_env/PickIsolated-v0"), 0.2, gate="after_backoff")
    with pytest.raises(ValueError, match="smoke.yaml: residual gate 'after_backoff' needs residual base 'oracle'"):
        load_config(_smoke_config(tmp_path, residual_gate="after_backoff"))
    with pytest.raises(ValueError, match="residual_opening must be true or false, got 'yes'"):
        load_config(_smoke_config(tmp_path, residual_opening="yes"))


@pytest.mark.slow
def test_a_gated_residual_model_trains_saves_and_loads_with_its_gate(tmp_path):
    """``residual_gate: after_backoff`` and ``residual_opening: true`` train, are saved in the run's
    config and come back through ``make_policy`` as a gated agent correcting the opening too."""
    from agents.training.train import load_config, train

    cfg = load_config(_smoke_config(tmp_path, env_id="berry_env/PickDense-v0", env_kwargs={"obs_mode": "privileged"},
                                    residual_base="oracle", residual_gate="after_backoff", residual_opening=True,
                                    n_envs=1, vec_env="dummy", total_timesteps=128, eval_freq=10_000,
                                    checkpoint_freq=10_000,
                                    hyperparams={"n_steps": 64, "batch_size": 32, "n_epochs": 1}))
    run = train(cfg, progress_bar=False)
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert (saved["residual_gate"], saved["residual_opening"]) == ("after_backoff", True)
    agent = make_policy(str(run / "model.zip"), gym.make("berry_env/PickDense-v0", obs_mode="privileged"))
    assert isinstance(agent, ResidualAgent) and (agent.gate, agent.dims) == ("after_backoff", 4)


def test_residual_base_is_checked():
    with pytest.raises(ValueError, match="residual base must be one of .*'teacher'"):
        ResidualWrapper(gym.make("berry_env/PickIsolated-v0"), scale=0.2, base="teacher")


def _berry_train_only_keys(path) -> list:
    from agents.training.zoo import BERRY_TRAIN_ONLY_KEYS

    return sorted(set(yaml.safe_load(path.read_text())) & set(BERRY_TRAIN_ONLY_KEYS))


TRAIN_CONFIGS = sorted(p for p in (ROOT / "configs" / "train").glob("*.yaml") if not _berry_train_only_keys(p))
"""The train configs rl-zoo3 can run (none of ``BERRY_TRAIN_ONLY_KEYS``)."""
FINETUNE_CONFIGS = sorted(p for p in (ROOT / "configs" / "train").glob("*.yaml") if _berry_train_only_keys(p))


def _zoo_cmd(train_config, *args):
    """``python -m agents.training.zoo`` with the hyperparameters of ``configs/train/<train_config>``."""
    return [sys.executable, "-m", "agents.training.zoo", "--train-config",
            str(ROOT / "configs" / "train" / train_config), "--gym-packages", "berry_env", *args]


class _StopAfterReading(Exception):
    pass


def _hyperparameters_rl_zoo3_reads(monkeypatch, tmp_path, argv):
    """Run ``agents.training.zoo.main(argv)`` in this process until rl-zoo3 has read its hyperparameters
    file; returns ``(algo, env id, hyperparameters)`` as rl-zoo3's ExperimentManager has them."""
    from rl_zoo3.exp_manager import ExperimentManager

    from agents.training.zoo import main

    seen = {}
    real_read = ExperimentManager.read_hyperparameters

    def read_and_stop(self):
        hyperparams, _ = real_read(self)
        seen.update(algo=self.algo, env_id=self.env_name.gym_id, hyperparams=hyperparams)
        raise _StopAfterReading

    with monkeypatch.context() as patch, pytest.raises(_StopAfterReading):
        patch.setattr(ExperimentManager, "read_hyperparameters", read_and_stop)
        patch.setattr(sys, "argv", list(sys.argv))  # rl-zoo3 parses sys.argv, which main sets
        main([*argv, "--gym-packages", "berry_env", "--log-folder", str(tmp_path), "--eval-freq", "-1"])
    return seen["algo"], seen["env_id"], seen["hyperparams"]


@pytest.mark.slow
@pytest.mark.parametrize("path", TRAIN_CONFIGS, ids=[p.stem for p in TRAIN_CONFIGS])
def test_rl_zoo3_reads_the_hyperparameters_of_the_train_config(path, monkeypatch, tmp_path):
    """``agents.training.zoo --train-config`` gives rl-zoo3 the hyperparameters ``berry train`` trains
    with: the same algorithm, env, steps, envs, policy, policy kwargs, algorithm kwargs and residual
    wrapper, and nothing else but the Monitor's ``is_success``."""
    from agents.inference.algorithms import algorithm_entry
    from agents.training.train import load_config
    from agents.training.zoo import MONITOR_KWARGS

    cfg = load_config(path)
    algo, env_id, hp = _hyperparameters_rl_zoo3_reads(monkeypatch, tmp_path, ["--train-config", str(path)])
    assert algo == algorithm_entry(cfg["algo"]).zoo_name and env_id == cfg["env_id"]
    expected = {"n_envs": cfg["n_envs"], "n_timesteps": cfg["total_timesteps"], "policy": cfg["policy"],
                **cfg["hyperparams"], "monitor_kwargs": MONITOR_KWARGS}
    if cfg["residual"]:
        wrapper = {"scale": cfg["residual_scale"], "base": cfg["residual_base"]}
        if cfg["residual_gate"] != "always":
            wrapper["gate"] = cfg["residual_gate"]
        if cfg["residual_opening"]:
            wrapper["opening"] = True
        expected["env_wrapper"] = [{"agents.inference.residual.ResidualWrapper": wrapper}]
    if cfg["env_kwargs"]:
        expected["env_kwargs"] = cfg["env_kwargs"]
    policy_kwargs = hp.pop("policy_kwargs", "dict()")
    assert isinstance(policy_kwargs, str)  # rl-zoo3's convention: a string it evaluates
    assert eval(policy_kwargs) == cfg["policy_kwargs"]
    assert hp == expected
    # another env trains the same hyperparameters there
    _, env_id, other = _hyperparameters_rl_zoo3_reads(
        monkeypatch, tmp_path, ["--train-config", str(path), "--env", "berry_env/PickCluster-v0"])
    other.pop("policy_kwargs", None)
    assert env_id == "berry_env/PickCluster-v0" and other == expected


@pytest.mark.parametrize("path", FINETUNE_CONFIGS, ids=[p.stem for p in FINETUNE_CONFIGS])
def test_zoo_train_refuses_a_config_with_berry_train_only_keys(path):
    from agents.training.train import load_config
    from agents.training.zoo import zoo_hyperparams

    keys = re.escape(str(_berry_train_only_keys(path)))
    with pytest.raises(ValueError, match=keys + ": rl-zoo3 has no equivalent of these berry train keys"):
        zoo_hyperparams(load_config(path))


def test_rl_zoo3_builds_the_tqc_of_the_train_config(monkeypatch, tmp_path):
    """The TQC that rl-zoo3 builds from ``configs/train/tqc_dense_residual.yaml`` has that config's
    settings, and acts in the residual wrapper (3 corrections, not the env's 5 actions)."""
    from rl_zoo3.exp_manager import ExperimentManager
    from sb3_contrib import TQC

    from agents.training.train import load_config
    from agents.training.zoo import main

    cfg = load_config(ROOT / "configs" / "train" / "tqc_dense_residual.yaml")
    built = []
    monkeypatch.setattr(ExperimentManager, "learn", lambda self, model: built.append(model))
    monkeypatch.setattr(ExperimentManager, "save_trained_model", lambda self, model: None)
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    main(["--train-config", str(ROOT / "configs" / "train" / "tqc_dense_residual.yaml"), "--gym-packages",
          "berry_env", "--log-folder", str(tmp_path), "--eval-freq", "-1", "--device", "cpu", "--seed", "1"])
    (model,) = built
    try:
        hp = cfg["hyperparams"]
        assert isinstance(model, TQC) and model.n_envs == cfg["n_envs"] and model.action_space.shape == (3,)
        for key in ("buffer_size", "learning_starts", "batch_size", "tau", "gamma", "gradient_steps",
                    "top_quantiles_to_drop_per_net", "ent_coef"):
            assert getattr(model, key) == hp[key], key
        assert model.train_freq.frequency == hp["train_freq"] and model.lr_schedule(1.0) == hp["learning_rate"]
        assert model.policy_kwargs["net_arch"] == cfg["policy_kwargs"]["net_arch"]
        assert model.policy_kwargs["log_std_init"] == cfg["policy_kwargs"]["log_std_init"]
        assert model.env.get_attr("scale") == [cfg["residual_scale"]] * cfg["n_envs"]
    finally:
        model.env.close()


def test_zoo_train_refuses_a_second_source_of_hyperparameters(tmp_path):
    from agents.training.zoo import zoo_argv

    config = ROOT / "configs" / "train" / "tqc_dense_residual.yaml"
    conf = tmp_path / "hp.yml"
    argv = zoo_argv(["-n", "300"], config, conf)
    assert argv == ["--algo", "tqc", "--env", "berry_env/PickDense-v0", "-n", "300", "-conf", str(conf)]
    assert list(yaml.safe_load(conf.read_text())) == ["berry_env/PickDense-v0"]
    with pytest.raises(ValueError, match="leave out -conf"):
        zoo_argv(["-conf", "other.yml"], config, conf)
    with pytest.raises(ValueError, match=r"--algo sac: .* trains 'tqc'"):
        zoo_argv(["--algo=sac"], config, conf)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(dict(yaml.safe_load(config.read_text()), hyperparams={"n_envs": 4})))
    with pytest.raises(ValueError, match=r"hyperparams \['n_envs'\]"):
        zoo_argv([], bad, conf)


@pytest.mark.slow
def test_rl_zoo3_trains_from_the_ppo_train_config(tmp_path):
    """``configs/train/ppo_dense.yaml`` (plain PPO) trains under rl-zoo3 (cut down, on PickIsolated-v0)."""
    cmd = _zoo_cmd("ppo_dense.yaml", "--env", "berry_env/PickIsolated-v0", "-n", "512", "--log-folder",
                   str(tmp_path), "--eval-freq", "-1", "-params", "n_steps:256", "batch_size:128", "n_epochs:1")
    subprocess.run(cmd, check=True, capture_output=True, cwd=tmp_path)
    assert list(tmp_path.glob("ppo/*/*.zip"))


@pytest.mark.slow
def test_rl_zoo3_trains_the_tqc_residual_config(tmp_path):
    """``configs/train/tqc_dense_residual.yaml`` (TQC, the env in ResidualWrapper) trains under rl-zoo3
    (cut down, on PickIsolated-v0)."""
    cmd = _zoo_cmd("tqc_dense_residual.yaml", "--env", "berry_env/PickIsolated-v0", "-n", "300",
                   "--log-folder", str(tmp_path), "--eval-freq", "-1", "-params", "learning_starts:100",
                   "buffer_size:1000", "batch_size:32", "policy_kwargs:dict(net_arch=[32, 32], log_std_init=-3)")
    subprocess.run(cmd, check=True, capture_output=True, cwd=tmp_path)
    from sb3_contrib import TQC

    (zip_path,) = tmp_path.glob("tqc/*/berry_env-PickIsolated-v0.zip")
    model = TQC.load(zip_path)
    assert model.action_space.shape == (3,)  # the residual's corrections, not the env's 5 actions


@pytest.mark.slow
def test_zoo_train_runs_rl_zoo3_with_polling_workers(tmp_path):
    """``python -m agents.training.zoo`` is rl-zoo3's script; with ``--vec-env subproc`` its envs run in
    PollingSubprocVecEnv (rl-zoo3's ``default_vec_env_cls`` hook), and a short run trains and saves."""
    from rl_zoo3.exp_manager import ExperimentManager

    from agents.training.vec_env import PollingSubprocVecEnv
    from agents.training.zoo import configure

    try:
        assert configure(["--algo", "ppo", "--vec-env", "subproc"]) is PollingSubprocVecEnv
        assert ExperimentManager.default_vec_env_cls is PollingSubprocVecEnv
        assert configure(["--vec-env=subproc"]) is PollingSubprocVecEnv
        assert configure(["--algo", "ppo"]) is None and ExperimentManager.default_vec_env_cls is None
        assert configure(["--vec-env", "dummy"]) is None
    finally:
        ExperimentManager.default_vec_env_cls = None
    cmd = _zoo_cmd("ppo_dense.yaml", "--env", "berry_env/PickIsolated-v0", "-n", "512", "--vec-env", "subproc",
                   "--log-folder", str(tmp_path), "--eval-freq", "-1",
                   "-params", "n_envs:2", "n_steps:128", "batch_size:128", "n_epochs:1")
    subprocess.run(cmd, check=True, capture_output=True, cwd=tmp_path)
    assert list(tmp_path.glob("ppo/*/*.zip"))


@pytest.mark.slow
def test_bench_reduced_writes_table_and_plot(tmp_path):
    from agents.evaluation.bench import run

    results = run(episodes=2, seed=2_000_000, workers=1, out=tmp_path, policies=[])
    assert {r["env_id"] for r in results} == {"berry_env/PickIsolated-v0", "berry_env/PickCluster-v0",
                                              "berry_env/PickDense-v0"}
    assert (tmp_path / "bench.md").is_file() and (tmp_path / "bench.png").is_file()
    table = (tmp_path / "bench.md").read_text()
    assert "| berry_env/PickDense-v0 | baseline |" in table
    # the privileged oracle is a reference row, said to be one
    assert "| berry_env/PickDense-v0 | oracle (privileged) |" in table and "not a policy the device" in table
    assert [r["policy"] for r in results] == ["baseline", "oracle (privileged)",
                                              "oracle aimed by the cameras (privileged)"] * 3
    assert [r["privileged"] for r in results] == [False, True, True] * 3
    # each policy row is compared with the controller's run on the same seeds, episode by episode
    assert "damage-free vs controller, paired" in table
    for base, oracle in zip(results[::3], results[1::3]):
        c = oracle["vs_baseline"]
        wins = sum(e["damage_free_success"] for e in oracle["episodes_detail"])
        base_wins = sum(e["damage_free_success"] for e in base["episodes_detail"])
        assert c["only_policy"] - c["only_reference"] == wins - base_wins
        assert "vs_baseline" not in base
    without = run(episodes=1, seed=2_000_000, workers=1, out=tmp_path / "no_oracle", policies=[], oracle=False)
    assert [r["policy"] for r in without] == ["baseline"] * 3
    assert "oracle (privileged)" not in (tmp_path / "no_oracle" / "bench.md").read_text()
    assert "paired columns" not in (tmp_path / "no_oracle" / "bench.md").read_text()  # no paired column to explain
    assert "vs baseline-cameras" not in table  # no controller on both cameras in the run, no column for it
    # with the controller on both cameras in the bench, the rows after it are compared with it too
    camera = run(episodes=2, seed=2_000_000, workers=1, out=tmp_path / "camera", policies=["baseline-cameras"])
    assert [r["policy"] for r in camera] == ["baseline", "baseline-cameras", "oracle (privileged)",
                                             "oracle aimed by the cameras (privileged)"] * 3
    assert "vs baseline-cameras, paired" in (tmp_path / "camera" / "bench.md").read_text()
    for base, cam, oracle in zip(camera[::4], camera[1::4], camera[2::4]):
        assert "vs_cameras_baseline" not in base and "vs_cameras_baseline" not in cam
        assert oracle["vs_baseline_shippable"]["key"] == "shippable_success"
        c = oracle["vs_cameras_baseline"]
        wins = sum(e["damage_free_success"] for e in oracle["episodes_detail"])
        cam_wins = sum(e["damage_free_success"] for e in cam["episodes_detail"])
        assert c["only_policy"] - c["only_reference"] == wins - cam_wins


def test_paired_comparison_counts_discordant_episodes_and_gives_the_exact_mcnemar_p():
    from agents.evaluation import paired_comparison

    def run(picks):
        return [{"seed": 10 + i, "damage_free_success": bool(x)} for i, x in enumerate(picks)]

    # 19 episodes only the policy picked, 10 only the reference, 5 both, 3 neither
    policy, reference = run([1] * 19 + [0] * 10 + [1] * 5 + [0] * 3), run([0] * 19 + [1] * 10 + [1] * 5 + [0] * 3)
    c = paired_comparison(policy, reference)
    assert (c["only_policy"], c["only_reference"]) == (19, 10)
    # two-sided exact binomial tail of 10 or fewer of 29 at 1/2, written out
    assert c["p_value"] == pytest.approx(2 * sum(math.comb(29, i) for i in range(11)) / 2**29)
    assert c["p_value"] == pytest.approx(0.136, abs=5e-4)
    assert paired_comparison(run([1] * 5), run([0] * 5))["p_value"] == pytest.approx(0.0625)  # 2 / 2^5
    assert paired_comparison(run([1, 0]), run([0, 1]))["p_value"] == 1.0
    assert paired_comparison(run([1, 1]), run([1, 1]))["p_value"] == 1.0  # no discordant episode
    with pytest.raises(ValueError, match="same seeds"):
        paired_comparison(run([1, 0]), run([1, 0, 1]))


def test_make_policy_rejects_unknown():
    env = gym.make("berry_env/PickIsolated-v0")
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        make_policy("nope", env)


@pytest.mark.slow
@pytest.mark.parametrize("folder, name, picks", [("tests/data/policies", "ppo_dense_residual", 4),
                                                 ("tests/data/policies", "tqc_dense_residual", 5),
                                                 ("agents/policies", "student_dense_cameras", 6)])
def test_dense_policy_on_fixed_seeds(folder, name, picks):
    """A PickDense policy (shipped, or one of the residual test policies), on 10 fixed held-out
    seeds (2,100,000+), on the observation its config names, picks exactly ``picks`` without
    damage, as measured on the code as committed (on the same seeds the paper's controller picks 5,
    the controller on the camera stream 5, the oracle 9; the student's network alone, without the
    hand-over its config names, 6).  Episodes are the same bits on every CPU
    (``tests/test_cpu_independence.py``), so any other count means the policy, its inference or
    the env changed."""
    policy = ROOT / folder / f"{name}.zip"
    result = evaluate(str(policy), "berry_env/PickDense-v0", 10, seed=2_100_000, workers=1)
    assert sum(e["damage_free_success"] for e in result["episodes_detail"]) == picks
    if name == "student_dense_cameras":
        alone = evaluate(str(policy), "berry_env/PickDense-v0", 10, seed=2_100_000, workers=1,
                         policy_options={"handover": "none"})
        assert sum(e["damage_free_success"] for e in alone["episodes_detail"]) == 6


@pytest.mark.slow
def test_shipped_backoff_residual_on_fixed_seeds_is_the_oracle_but_where_it_backs_off():
    """``ppo_dense_privileged_backoff`` (PPO correcting the oracle from its first back-off), on 40
    fixed held-out PickDense seeds (2,100,000+), picks exactly 34 without damage, as measured on the
    code as committed (the oracle 35), and its episodes are the oracle's on the same observation,
    bit for bit, but for the four in which the oracle backs off (seeds 2,100,015, 025, 028 and
    031)."""
    policy = ROOT / "agents" / "policies" / "ppo_dense_privileged_backoff.zip"
    mine = evaluate(str(policy), "berry_env/PickDense-v0", 40, seed=2_100_000, workers=1)["episodes_detail"]
    oracle = evaluate("oracle", "berry_env/PickDense-v0", 40, seed=2_100_000, workers=1,
                      env_kwargs={"obs_mode": "privileged"})["episodes_detail"]  # the policy's observation
    assert sum(e["damage_free_success"] for e in mine) == 34
    assert sum(e["damage_free_success"] for e in oracle) == 35
    differ = [a["seed"] for a, b in zip(mine, oracle) if a["episode_hash"] != b["episode_hash"]]
    assert differ == [2_100_015, 2_100_025, 2_100_028, 2_100_031]


@pytest.mark.slow
def test_bench_json_keeps_every_episode_and_check_reproduces_it(tmp_path):
    """bench.json holds the per-episode records with their hashes; ``check`` runs the same bench
    again and finds nothing to report; a record changed in the file is reported, naming its field."""
    import json

    from agents.evaluation.bench import check, run

    run(episodes=1, seed=2_000_000, workers=1, out=tmp_path, policies=[], oracle=False)
    saved = json.loads((tmp_path / "bench.json").read_text())
    assert saved["episodes"] == 1 and saved["policies"] == ["baseline"] and saved["oracle"] is False
    records = [e for row in saved["rows"] for e in row["episodes_detail"]]
    assert len(records) == 3 and all(len(e["episode_hash"]) == 64 for e in records)
    assert check(tmp_path / "bench.json", workers=2) == []  # 2 workers: the same records as 1
    saved["rows"][2]["episodes_detail"][0]["episode_hash"] = "0" * 64
    saved["rows"][0]["damage_free_success_rate"] = 0.5
    (tmp_path / "tampered.json").write_text(json.dumps(saved))
    problems = check(tmp_path / "tampered.json", workers=1)
    assert len(problems) == 2
    assert "PickIsolated-v0 baseline: damage_free_success_rate is 1.0, the reference has 0.5" in problems[0]
    assert "PickDense-v0 baseline: episode of seed 2000000 differs in episode_hash" in problems[1]


def test_episode_hash_sees_one_bit_and_ignores_the_sign_of_zero():
    import gymnasium as gym

    from berry_env.fingerprint import EpisodeFingerprint

    env = gym.make("berry_env/PickIsolated-v0")
    try:
        obs, info = env.reset(seed=3)
        digests = []
        for action, nudge in (([0.0, -0.0, 0.5, 0.0, -1.0], 0.0), ([-0.0, 0.0, 0.5, 0.0, -1.0], 0.0),
                              ([0.0, 0.0, 0.5, 0.0, -1.0], 1.0)):
            fp = EpisodeFingerprint()
            o = obs.copy()
            o[0] = np.nextafter(o[0], np.float32(2.0)) if nudge else o[0]
            fp.reset(o, info)
            fp.action(np.array(action))
            digests.append(fp.finish(env))
        assert digests[0] == digests[1] != digests[2]
    finally:
        env.close()


def test_episode_hash_does_not_see_rl_zoo3s_time_limit_key():
    """rl-zoo3's TimeLimit (in effect once rl_zoo3 is imported) adds ``TimeLimit.truncated`` to the last
    step's info; the digest of an episode is the same with and without it, and sees other info keys."""
    import gymnasium as gym

    from berry_env.fingerprint import run_fingerprinted

    class AddsKey(gym.Wrapper):
        def __init__(self, env, key):
            super().__init__(env)
            self.key = key

        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            if truncated:
                info = {**info, self.key: True}
            return obs, reward, terminated, truncated, info

    class Still:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(5, dtype=np.float32), state

    digests = []
    for key in (None, "TimeLimit.truncated", "other"):
        env = gym.make("berry_env/PickIsolated-v0", max_episode_steps=3)
        env = AddsKey(env, key) if key else env
        try:
            digest, info, steps = run_fingerprinted(env, Still(), 5)
        finally:
            env.close()
        assert steps == 3
        digests.append(digest)
    assert digests[0] == digests[1] != digests[2]
