"""``berry distill`` with ``dataset:`` (agents/training/recorded.py): round 0 from a recorded
dataset gives the student inputs, labels and closing flags that the same episodes give live, a
run trains on them, and a dataset that does not fit the config is refused naming why."""

from __future__ import annotations

import csv
import re

import gymnasium as gym
import numpy as np
import pytest
import yaml

import berry_env  # noqa: F401
from agents.inference.history import HistoryPolicy
from agents.inference.registry import make_policy
from agents.training import distill
from agents.training.recorded import dataset_round, student_inputs

ENV = "berry_env/PickIsolated-v0"
CAMERA = {"obs_mode": "camera"}
SEED = 20


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two of the oracle's episodes on PickIsolated-v0 (camera mode), seeds 20 and 21."""
    pytest.importorskip("minari")
    from agents.datasets.collect import collect_dataset

    return collect_dataset("oracle", ENV, 2, SEED, tmp_path_factory.mktemp("data") / "oracle-v0", env_kwargs=CAMERA)


def _live(seeds, history):
    """``distill.collect``'s round of the oracle's own episodes (beta 1) on ``seeds``."""
    env = gym.make(ENV, **CAMERA)
    try:
        return distill.collect(env, make_policy("oracle", env), HistoryPolicy(None, history), seeds, 1.0,
                               np.random.default_rng(0))
    finally:
        env.close()


def _config(tmp_path, source, **over):
    cfg = {"env_id": ENV, "env_kwargs": CAMERA, "teacher": "oracle", "dataset": str(source), "history": 3,
           "net_arch": [16, 16], "rounds": 1, "episodes_per_round": 2, "eval_episodes": 1, "eval_workers": 1,
           "epochs": 2, "seed": 7, "out_dir": str(tmp_path / "run")}
    cfg.update(over)
    path = tmp_path / "distill.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_round_0_from_the_dataset_is_the_live_round_of_the_same_episodes(recorded):
    x, y, stats = dataset_round(recorded, 3, 2)
    live_x, live_y, live = _live([SEED, SEED + 1], 3)
    assert x.dtype == live_x.dtype == np.float32 and x.shape == live_x.shape and x.shape[1] == 3 * 19
    assert np.array_equal(x, live_x) and np.array_equal(y, live_y)
    assert np.array_equal(stats["teacher_closing"], live["teacher_closing"]) and stats["teacher_closing"].any()
    assert stats["steps"] == live["steps"] == len(y) and stats["success"] == live["success"]
    one, _, _ = dataset_round(recorded, 3, 1)  # the first episodes only
    assert np.array_equal(one, x[:len(one)]) and len(one) < len(x)


def test_the_history_is_stacked_as_a_live_students():
    observations = np.arange(12, dtype=np.float32).reshape(4, 3)
    stacked = student_inputs(observations, 2)
    assert np.array_equal(stacked[0], [0, 1, 2, 0, 1, 2])  # the first observation repeated
    assert np.array_equal(stacked[3], [6, 7, 8, 9, 10, 11])
    live = HistoryPolicy(None, 2)
    assert np.array_equal(stacked, np.array([live.stack(o) for o in observations]))


def test_a_dataset_that_does_not_fit_the_config_is_refused(tmp_path, recorded):
    assert distill.load_config(_config(tmp_path, recorded))["dataset"] == str(recorded)
    refused = [
        ({"teacher": "baseline"}, "holds episodes of 'oracle', the teacher is 'baseline'"),
        ({"teacher_options": {"hold_tolerance": 0.01}}, "default options"),
        ({"env_kwargs": {"obs_mode": "cameras"}}, "recorded with env_kwargs {'obs_mode': 'camera'}"),
        ({"train_env_ids": ["berry_env/PickDense-v0"]}, "recorded on 'berry_env/PickIsolated-v0'"),
        ({"episodes_per_round": 3}, "holds 2 episodes, fewer than the 3"),
        ({"beta0": 0.5}, "beta0 must be 1"),
        ({"eval_seed": 21}, "seeds 20..21 overlap the held-out seeds 21..21"),
        ({"dataset": str(tmp_path / "nowhere")}, "is not a berry collect dataset"),
    ]
    for over, message in refused:
        with pytest.raises(ValueError, match=re.escape(message)):
            distill.load_config(_config(tmp_path, recorded, **over))


@pytest.mark.slow
def test_a_run_with_a_dataset_trains_on_its_episodes_then_goes_on_live(tmp_path, recorded):
    from berry_cli import cli

    path = _config(tmp_path, recorded, rounds=2)
    assert cli.main(["distill", "--config", str(path), "--no-progress"]) == 0
    run = tmp_path / "run"
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["round"]) for r in rows] == [0, 1]
    data = np.load(run / "data.npz")
    live_x, live_y, live = _live([SEED, SEED + 1], 3)
    n = len(live_y)
    assert int(rows[0]["labelled_steps"]) == n and float(rows[0]["rollout_success"]) == live["success"]
    assert np.array_equal(data["inputs"][:n], live_x) and np.array_equal(data["labels"][:n], live_y)
    assert np.array_equal(data["teacher_closing"][:n], live["teacher_closing"])
    assert int(rows[1]["labelled_steps"]) > n  # round 1 ran live, seeds 7 + 2 ...
    saved = yaml.safe_load((run / "round_0" / "config.yaml").read_text())
    assert saved["dataset"] == str(recorded) and saved["history"] == 3
    assert (run / "best" / "model.zip").is_file()
