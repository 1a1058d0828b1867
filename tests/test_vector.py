"""Vector-env workers that poll their pipe (berry_env.vector, agents.training.vec_env): the same episodes
as the stock workers, a polling time that is checked, and a connection that still blocks."""

import functools
import math
import multiprocessing as mp
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401  (registers the ids)
from berry_env.vector import PollingConnection, check_poll_s, polling_worker, polling_worker_with

ENV_ID = "berry_env:berry_env/PickCluster-v0"
STEPS = 40  # PickCluster-v0 episodes reach past this; an autoreset is forced below


def _actions(n_envs: int, seed: int = 5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, size=(STEPS, n_envs, 5)).astype(np.float32)
    actions[..., 4] = -1.0
    actions[STEPS // 2, 0, 4] = 1.0  # env 0 cuts half way: its episode ends and the vector env resets it
    return actions


def _gymnasium_rollout(worker) -> list:
    fns = [functools.partial(gym.make, ENV_ID) for _ in range(2)]
    envs = gym.vector.AsyncVectorEnv(fns, context="forkserver", worker=worker)
    try:
        out = [envs.reset(seed=11)[0]]
        for a in _actions(2):
            obs, rew, term, trunc, _ = envs.step(a)
            out += [obs, rew, term, trunc]
        return out
    finally:
        envs.close()


@pytest.mark.slow
def test_polling_async_worker_gives_the_stock_workers_episodes():
    stock = _gymnasium_rollout(None)
    assert any(np.any(t) for t in stock[3::4]), "the forced cut should end an episode"
    for worker in (polling_worker, polling_worker_with(0.0)):
        polled = _gymnasium_rollout(worker)
        assert len(stock) == len(polled)
        for a, b in zip(stock, polled):
            np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_polling_subproc_vec_env_gives_subproc_vec_envs_episodes():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from agents.training.vec_env import PollingSubprocVecEnv

    def rollout(cls, **kwargs):
        venv = cls([functools.partial(gym.make, ENV_ID) for _ in range(2)], start_method="forkserver", **kwargs)
        try:
            venv.seed(11)
            out = [venv.reset()]
            for a in _actions(2):
                obs, rew, done, _ = venv.step(a)
                out += [obs, rew, done]
            return out
        finally:
            venv.close()

    stock = rollout(SubprocVecEnv)
    assert any(np.any(d) for d in stock[3::3])
    for poll_s in (0.002, 0.0):
        polled = rollout(PollingSubprocVecEnv, poll_s=poll_s)
        for a, b in zip(stock, polled):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [-0.001, math.nan, math.inf, "0.002", True, None])
def test_a_bad_polling_time_is_named(bad):
    with pytest.raises(ValueError, match="poll_s"):
        check_poll_s(bad)
    with pytest.raises(ValueError, match=repr(bad).replace("(", r"\(")):
        polling_worker_with(bad)


def test_a_bad_polling_time_fails_before_any_worker_starts():
    from agents.training.vec_env import PollingSubprocVecEnv

    before = set(mp.active_children())
    with pytest.raises(ValueError, match="-1"):
        PollingSubprocVecEnv([functools.partial(gym.make, ENV_ID)], poll_s=-1)
    assert set(mp.active_children()) == before


def test_polling_connection_returns_what_comes_during_and_after_its_polling_time():
    here, there = mp.Pipe()
    conn = PollingConnection(here, poll_s=0.05)
    there.send("now")
    assert conn.recv() == "now"
    # sent while the connection polls
    threading.Timer(0.01, there.send, args=("soon",)).start()
    assert conn.recv() == "soon"
    # sent after the polling time: recv has gone on to block, and still gets it
    threading.Timer(0.2, there.send, args=("late",)).start()
    t0 = time.perf_counter()
    assert conn.recv() == "late"
    assert time.perf_counter() - t0 >= 0.15
    conn.send("reply")  # the rest is the wrapped connection's
    assert there.recv() == "reply"
    here.close(), there.close()


def test_training_config_checks_the_polling_time(tmp_path):
    from agents.training.train import load_config

    path = tmp_path / "bad.yaml"
    path.write_text("algo: ppo\nenv_id: berry_env/PickIsolated-v0\ntotal_timesteps: 100\nseed: 1\n"
                    "eval_seed: 900000\nworker_poll_s: -0.5\n")
    with pytest.raises(ValueError, match=r"worker_poll_s.*-0\.5"):
        load_config(path)
    path.write_text(path.read_text().replace("-0.5", "0"))
    assert load_config(path)["worker_poll_s"] == 0



@pytest.mark.filterwarnings("ignore::UserWarning")  # Gymnasium reports the worker's error as it re-raises it
def test_an_env_error_in_a_polling_worker_reaches_the_main_process_named():
    envs = gym.vector.AsyncVectorEnv([functools.partial(gym.make, ENV_ID)], context="forkserver",
                                     worker=polling_worker)
    try:
        envs.reset(seed=0)
        bad = np.zeros((1, 5), dtype=np.float32)
        bad[0, 2] = np.nan
        with pytest.raises(ValueError, match="nan"):
            envs.step(bad)
    finally:
        envs.close()


def _exit_while_building():
    import os

    os._exit(3)


@pytest.mark.slow
def test_a_worker_that_cannot_build_its_env_is_named_with_its_error():
    from agents.training.vec_env import PollingSubprocVecEnv, WorkerEnvBuildError

    before = set(mp.active_children())
    fns = [functools.partial(gym.make, ENV_ID), functools.partial(gym.make, ENV_ID, obs_mod="default")]
    with pytest.raises(WorkerEnvBuildError, match=r"worker 1 of 2 .*could not build its env: ValueError: .*'obs_mod'") as err:
        PollingSubprocVecEnv(fns, start_method="forkserver")
    assert err.value.worker == 1 and err.value.remote_type == "ValueError"
    assert "Traceback" in err.value.remote_traceback
    with pytest.raises(WorkerEnvBuildError, match="worker 0 of 1 .*died while building its env .exit code 3."):
        PollingSubprocVecEnv([_exit_while_building], start_method="forkserver")
    assert set(mp.active_children()) == before


@pytest.mark.slow
def test_berry_train_names_a_misspelt_env_kwarg(tmp_path, capsys):
    from agents.training.train import main

    path = tmp_path / "typo.yaml"
    path.write_text("algo: ppo\nenv_id: berry_env/PickIsolated-v0\nenv_kwargs: {obs_mod: default}\nn_envs: 2\n"
                    f"total_timesteps: 256\nseed: 1\neval_seed: 900000\nout_dir: {tmp_path / 'run'}\n")
    assert main(["--config", str(path), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "berry train: error: worker 0 of 2" in err and "'obs_mod'" in err
