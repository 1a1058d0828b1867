"""``berry distill`` (agents/training/distill.py): a DAgger smoke run that trains, saves, resumes, loads and
evaluates; the student's history; the teacher's labels on the student's own states."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import berry_env  # noqa: F401
from agents.inference.history import HistoryPolicy, stacked_space
from agents.training import distill, fitting
from berry_env.tasks.base import CUT_COMMAND, SERVO_COMMAND
from agents.evaluation import evaluate
from agents.inference.registry import make_policy, resolve_policy

ENV = "berry_env/PickIsolated-v0"
CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs" / "distill").glob("*.yaml"))


def _config(tmp_path, **over):
    cfg = {"env_id": ENV, "env_kwargs": {"obs_mode": "camera"}, "teacher": "oracle", "history": 3,
           "net_arch": [16, 16], "rounds": 2, "episodes_per_round": 2, "eval_episodes": 2, "eval_workers": 1,
           "epochs": 2, "seed": 7, "out_dir": str(tmp_path / "run")}
    cfg.update(over)
    path = tmp_path / "distill.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_a_small_run_trains_saves_resumes_loads_and_evaluates(tmp_path):
    from berry_cli import cli

    path = _config(tmp_path)
    assert cli.main(["distill", "--config", str(path), "--no-progress"]) == 0
    run = tmp_path / "run"
    for name in ("model.zip", "config.yaml", "data.npz", "state.json", "best/model.zip", "round_0/model.zip",
                 "round_1/model.zip"):
        assert (run / name).is_file(), name
    assert list((run / "tb").iterdir())  # TensorBoard events
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["round"]) for r in rows] == [0, 1]
    assert float(rows[0]["beta"]) == 1.0 and float(rows[1]["beta"]) == 0.5
    assert int(rows[1]["labelled_steps"]) > int(rows[0]["labelled_steps"]) > 0
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["seed"] == 7 and saved["history"] == 3 and saved["teacher"] == "oracle"
    # resume: one more round on top of the data so far
    assert cli.main(["distill", "--config", str(path), "--resume", str(run), "--rounds", "3", "--no-progress"]) == 0
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["round"]) for r in rows] == [0, 1, 2]
    assert int(rows[2]["labelled_steps"]) > int(rows[1]["labelled_steps"])
    # the student loads by path, on the env it was trained on, and evaluates like any policy
    model = str(run / "model.zip")
    assert resolve_policy(model).env_kwargs == {"obs_mode": "camera"}
    env = gym.make(ENV, obs_mode="camera")
    try:
        policy = make_policy(model, env)
        assert isinstance(policy, HistoryPolicy) and policy.history == 3
    finally:
        env.close()
    result = evaluate(model, ENV, 2, seed=900_000)
    assert result["episodes"] == 2 and len(result["episodes_detail"]) == 2


def test_the_history_is_gymnasiums_frame_stack():
    """The student's input equals FrameStackObservation(padding_type="reset") then FlattenObservation."""
    from gymnasium.wrappers import FlattenObservation, FrameStackObservation

    stacked = FlattenObservation(FrameStackObservation(gym.make(ENV, obs_mode="camera"), 4, padding_type="reset"))
    plain = gym.make(ENV, obs_mode="camera")
    history = HistoryPolicy(None, 4)
    a, _ = stacked.reset(seed=3)
    b, _ = plain.reset(seed=3)
    assert np.array_equal(a, history.stack(b))
    rng = np.random.default_rng(0)
    for _ in range(10):
        action = rng.uniform(-1, 1, 5).astype(np.float32)
        action[4] = -1.0
        a = stacked.step(action)[0]
        b = plain.step(action)[0]
        assert np.array_equal(a, history.stack(b))
    assert stacked.observation_space == stacked_space(plain.observation_space, 4)
    stacked.close()
    plain.close()


def test_with_beta_one_the_rollouts_are_the_teachers_and_every_step_is_labelled():
    env = gym.make(ENV, obs_mode="camera")
    teacher = make_policy("oracle", env)
    student = HistoryPolicy(None, 2)  # never asked to act: beta = 1
    x, y, stats = distill.collect(env, teacher, student, [20, 21], 1.0, np.random.default_rng(0))
    reference = evaluate("oracle", ENV, 2, seed=20, env_kwargs={"obs_mode": "camera"})
    assert stats["success"] == reference["success_rate"]
    assert stats["steps"] == sum(r["steps"] for r in reference["episodes_detail"]) == len(x) == len(y)
    assert x.shape[1] == 2 * env.observation_space.shape[0] and y.shape[1] == 5
    assert np.all(np.abs(y) <= 1.0)
    # the teacher's closing flag: on from its first closing step to its episode's end, each label
    # then shuts the fingers, and each of its cuts comes while it closes
    closing = stats["teacher_closing"]
    assert closing.shape == (len(y),) and closing.dtype == bool and closing.any()
    assert np.all(y[closing, SERVO_COMMAND] == -1.0)
    assert np.all(closing[y[:, CUT_COMMAND] > 0.0])
    first = reference["episodes_detail"][0]["steps"]
    for flags in (closing[:first], closing[first:]):
        assert flags.any() and flags[np.argmax(flags):].all()
    env.close()


def test_training_episodes_take_the_train_env_ids_in_turn():
    """With two envs and their teachers the episodes alternate: seed 20 in the first, 21 in the
    second, each the same steps as that env alone gives."""
    dense = "berry_env/PickDense-v0"
    envs = [gym.make(ENV, obs_mode="camera"), gym.make(dense, obs_mode="camera")]
    teachers = [make_policy("oracle", e) for e in envs]
    student = HistoryPolicy(None, 2)
    x, y, stats = distill.collect(envs, teachers, student, [20, 21], 1.0, np.random.default_rng(0))
    first, _, one = distill.collect(envs[0], teachers[0], student, [20], 1.0, np.random.default_rng(0))
    second, _, two = distill.collect(envs[1], teachers[1], student, [21], 1.0, np.random.default_rng(0))
    assert stats["steps"] == one["steps"] + two["steps"]
    assert np.array_equal(x, np.concatenate([first, second]))
    with pytest.raises(ValueError, match="2 envs but 1 teachers"):
        distill.collect(envs, teachers[:1], student, [20], 1.0, np.random.default_rng(0))
    for e in envs:
        e.close()


def test_config_errors_name_the_key(tmp_path):
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['round'\]"):
        distill.load_config(_config(tmp_path, round=3))
    with pytest.raises(ValueError, match="history must be a whole number >= 1, got 0"):
        distill.load_config(_config(tmp_path, history=0))
    with pytest.raises(ValueError, match=r"beta_decay must lie in \[0, 1\], got 1.5"):
        distill.load_config(_config(tmp_path, beta_decay=1.5))
    with pytest.raises(ValueError, match="standardise must be true or false, got 'yes'"):
        distill.load_config(_config(tmp_path, standardise="yes"))
    with pytest.raises(ValueError, match=r"train_env_ids \['berry_env/Nope-v0'\] are not registered"):
        distill.load_config(_config(tmp_path, train_env_ids=[ENV, "berry_env/Nope-v0"]))
    assert distill.load_config(_config(tmp_path))["train_env_ids"] == [ENV]


def test_the_cut_steps_weight():
    labels = np.full((10, 5), -1.0, dtype=np.float32)
    labels[[3, 7], 4] = 1.0
    assert fitting.cut_weight_of(labels, "balanced") == 4.0  # 8 steps without a cut, 2 with one
    assert fitting.cut_weight_of(labels, 10) == 10.0
    assert fitting.cut_weight_of(labels[:3], "balanced") == 1.0  # no cut at all


def test_the_close_margin_moves_only_the_servos_shut_labels():
    labels = np.array([[1.0, -1.0, 0.5, -1.0, -1.0], [0.0, 0.0, -1.0, -0.06, 1.0], [-1.0, 1.0, 0.0, 1.0, -1.0]],
                      dtype=np.float32)
    assert np.array_equal(fitting.fit_targets(labels), labels)
    moved = fitting.fit_targets(labels, 1.0)
    assert moved[0, SERVO_COMMAND] == -2.0
    moved[0, SERVO_COMMAND] = -1.0
    assert np.array_equal(moved, labels)  # motion, open servo and cut labels as they were
    assert labels[0, SERVO_COMMAND] == -1.0  # the labels themselves untouched
    labels[2, SERVO_COMMAND] = -1.0
    only = fitting.fit_targets(labels, 1.0, where=np.array([False, True, True]))
    assert only[0, SERVO_COMMAND] == -1.0 and only[2, SERVO_COMMAND] == -2.0  # where the teacher closes


def test_on_mixed_labels_the_close_margin_shuts_the_fingers(tmp_path):
    """One input labelled shut (-1) on 7 steps in 10 and open (-0.06) on 3: fitted as it is, the
    servo command is their mean, -0.72 (the fingers 4 degrees open); with a margin of 1 it is
    -1, the fingers shut."""
    cfg = distill.load_config(_config(tmp_path, history=1, net_arch=[8], standardise=False, learning_rate=0.01))
    env = gym.make(ENV, **cfg["env_kwargs"])
    try:
        inputs = np.tile(np.asarray(env.reset(seed=3)[0], dtype=np.float32), (100, 1))
    finally:
        env.close()
    labels = np.full((100, 5), -1.0, dtype=np.float32)
    labels[70:, SERVO_COMMAND] = -0.06
    commands = {}
    for margin in (0.0, 1.0):
        model = distill._new_student(cfg, gym.make(ENV, **cfg["env_kwargs"]))
        fitting.fit(model, inputs, labels, 300, 100, np.random.default_rng(0), close_margin=margin)
        commands[margin] = float(HistoryPolicy(model, 1).predict(inputs[0])[0][SERVO_COMMAND])
    assert commands[0.0] == pytest.approx(-0.718, abs=0.02)
    assert commands[1.0] == -1.0  # past the bound, clipped to it by predict


def test_teacher_options_reach_the_oracle(tmp_path):
    env = gym.make(ENV)
    try:
        teacher = make_policy("oracle", env, hold_tolerance=0.01, cut_tolerance=0.004, realign_before_cut=False)
        assert teacher.hold_tolerance == 0.01 and teacher.cut_tolerance == 0.004
        assert teacher.realign_before_cut is False and make_policy("oracle", env).realign_before_cut is True
    finally:
        env.close()
    with pytest.raises(ValueError, match="cut_weight must be 'balanced' or a number > 0, got 0"):
        distill.load_config(_config(tmp_path, cut_weight=0))
    with pytest.raises(ValueError, match="close_margin must be a number >= 0, got -0.5"):
        distill.load_config(_config(tmp_path, close_margin=-0.5))
    with pytest.raises(ValueError, match=r"close_margin_steps must be one of \['all', 'closing'\], got 'cut'"):
        distill.load_config(_config(tmp_path, close_margin_steps="cut"))


@pytest.mark.slow
def test_the_student_standardises_its_inputs_by_the_teachers_first_round(tmp_path):
    """After round 0 the student's extractor holds that round's input mean and spread; later rounds
    keep them; the saved student carries them and its portable actions are its torch actions."""
    from stable_baselines3 import PPO

    from agents.inference.portable import PortablePolicy
    from agents.inference.standardise import MIN_STD, StandardisingExtractor

    cfg = distill.load_config(_config(tmp_path, rounds=1))
    run = distill.distill(cfg, progress_bar=False, log=lambda *_: None)
    round0 = PPO.load(run / "round_0" / "model.zip", device="cpu")
    extractor = round0.policy.features_extractor
    assert isinstance(extractor, StandardisingExtractor)
    inputs = np.load(run / "data.npz")["inputs"]
    assert np.allclose(extractor.mean.numpy(), inputs.mean(axis=0), atol=1e-5)
    assert np.allclose(extractor.std.numpy(), np.maximum(inputs.std(axis=0), MIN_STD), rtol=1e-4)
    distill.distill(cfg | {"rounds": 2}, resume=run, progress_bar=False, log=lambda *_: None)
    round1 = PPO.load(run / "round_1" / "model.zip", device="cpu")
    assert np.array_equal(round1.policy.features_extractor.mean.numpy(), extractor.mean.numpy())
    x = inputs[:20]
    want = round1.predict(x, deterministic=True)[0]
    assert np.abs(PortablePolicy(round1).predict(x)[0] - want).max() <= 1e-5
    plain = distill._new_student(cfg | {"standardise": False}, gym.make(ENV, obs_mode="camera"))
    assert not isinstance(plain.policy.features_extractor, StandardisingExtractor)


def test_the_oracles_target_error_shifts_its_aim_and_none_leaves_its_episode_alone():
    from agents.evaluation import run_episode
    from baselines.oracle import OraclePolicy

    env = gym.make(ENV)
    try:
        plain = run_episode(env, OraclePolicy(env), 5)
        zero = run_episode(env, OraclePolicy(env, target_error=lambda: np.zeros(3)), 5)
        assert zero["episode_hash"] == plain["episode_hash"]
        shift = np.array([0.004, -0.002, 0.001])
        env.reset(seed=5)
        exact, shifted = OraclePolicy(env), OraclePolicy(env, target_error=lambda: shift)
        assert np.array_equal(shifted.cut_aim(), exact.cut_aim() + shift)
        moved = run_episode(env, OraclePolicy(env, target_error=lambda: np.array([0.03, 0.0, 0.0])), 5)
        assert moved["episode_hash"] != plain["episode_hash"]
    finally:
        env.close()


def test_teacher_noise_moves_the_rollouts_reproducibly(tmp_path):
    """DART: with ``teacher_noise`` the teacher's executed motion is perturbed, so its episode
    visits other states; the same generator state gives the same data."""
    env = gym.make(ENV, obs_mode="camera")
    teacher = make_policy("oracle", env)
    student = HistoryPolicy(None, 1)
    clean_x, clean_y, _ = distill.collect(env, teacher, student, [30], 1.0, np.random.default_rng(0))
    noisy_x, noisy_y, _ = distill.collect(env, teacher, student, [30], 1.0, np.random.default_rng(0), teacher_noise=0.3)
    n = min(len(clean_x), len(noisy_x))
    assert not np.array_equal(clean_x[:n], noisy_x[:n])  # the noise took the episode elsewhere
    again_x, again_y, _ = distill.collect(env, teacher, student, [30], 1.0, np.random.default_rng(0), teacher_noise=0.3)
    assert np.array_equal(again_x, noisy_x) and np.array_equal(again_y, noisy_y)
    assert np.all(np.abs(noisy_y) <= 1.0)
    env.close()
    with pytest.raises(ValueError, match="teacher_noise must lie in \\[0, 1\\], got 2"):
        distill.load_config(_config(tmp_path, teacher_noise=2))


@pytest.mark.slow
def test_a_run_continues_another_with_other_training_envs(tmp_path):
    """``continue_from`` starts from the other run's last round (its data, student and generator
    state), counts its rounds on from there, leaves that run as it was, and refuses a run whose
    input differs or that leaves no round to run."""
    first = distill.load_config(_config(tmp_path, rounds=1))
    run = distill.distill(first, progress_bar=False, log=lambda *_: None)
    before = (run / "progress.csv").read_text()
    n_before = len(np.load(run / "data.npz")["labels"])
    (tmp_path / "later").mkdir()
    cfg = distill.load_config(_config(tmp_path / "later", rounds=2, continue_from=str(run),
                                      out_dir=str(tmp_path / "later_run"),
                                      train_env_ids=[ENV, "berry_env/PickCluster-v0"]))
    out = distill.distill(cfg, progress_bar=False, log=lambda *_: None)
    rows = list(csv.DictReader(open(out / "progress.csv")))
    assert [int(r["round"]) for r in rows] == [1] and float(rows[0]["beta"]) == 0.5
    data = np.load(out / "data.npz")
    assert len(data["labels"]) == int(rows[0]["labelled_steps"]) > n_before
    assert np.array_equal(data["inputs"][:n_before], np.load(run / "data.npz")["inputs"])
    assert (out / "round_1" / "model.zip").is_file() and not (out / "round_0").exists()
    assert (run / "progress.csv").read_text() == before
    with pytest.raises(ValueError, match=r"history = 4 differs from 3"):
        distill.load_config(_config(tmp_path / "later", history=4, continue_from=str(run)))
    with pytest.raises(ValueError, match="is not a distillation run"):
        distill.load_config(_config(tmp_path / "later", continue_from=str(tmp_path / "nowhere")))
    with pytest.raises(ValueError, match="rounds = 1 leaves nothing to run after round 0"):
        distill.distill(distill.load_config(_config(tmp_path / "later", rounds=1, continue_from=str(run),
                                                    out_dir=str(tmp_path / "refused"))),
                        progress_bar=False, log=lambda *_: None)
    assert not (tmp_path / "refused").exists()  # refused before anything is written


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_each_shipped_config_reads_and_names_its_own_command(path, tmp_path):
    """Every config in configs/distill has only known keys and valid values, and its comment gives
    the command that runs it; a second stage's ``continue_from`` is the ``out_dir`` of another
    config here, whose input settings it shares (checked against a stand-in run of that config)."""
    cfg = yaml.safe_load(path.read_text())
    assert f"berry distill --config configs/distill/{path.name}" in path.read_text()
    if cfg.get("continue_from"):
        first = [p for p in CONFIGS if yaml.safe_load(p.read_text()).get("out_dir") == cfg["continue_from"]]
        assert len(first) == 1, f"no single config writes {cfg['continue_from']}"
        run = tmp_path / "first_stage"
        run.mkdir()
        (run / "state.json").write_text("{}")
        (run / "config.yaml").write_text(yaml.safe_dump(distill.load_config(first[0])))
        cfg["continue_from"] = str(run)
        path = tmp_path / path.name
        path.write_text(yaml.safe_dump(cfg))
    loaded = distill.load_config(path)
    assert loaded["out_dir"].startswith("runs/")

