"""Distributed hyperparameter search: two rl-zoo3 ``--optimize`` workers share one Optuna study.

The same command line runs on several machines against one PostgreSQL database
(``--storage postgresql://...``); here two worker processes share a local Optuna journal file
(rl-zoo3 opens a ``--storage`` path ending in ``.log`` as Optuna's ``JournalStorage``), and, with
``BERRY_OPTUNA_STORAGE`` set, a database server.

Not SQLite: the test queues its trials (``enqueue_trial``), and two processes taking queued trials
from one SQLite file can take the same one (SQLite has no row locks; seen once in CI: "Cannot tell
a COMPLETE trial"); the journal file appends under a file lock, and a server locks the row.
"""

import importlib.util
import os
import re
import subprocess
import sys
import uuid
from pathlib import Path

import optuna
import pytest

ROOT = Path(__file__).resolve().parents[1]

N_WORKERS = 2
TRIALS_PER_WORKER = 2
# rl-zoo3's PPO sampler draws n_steps up to 2**12 (x n_envs=2 per rollout) and n_epochs up to 20, so
# two trials of a 256-step budget took 88 s in one unloaded process.  The test enqueues trials that fix only the
# cost-driving parameters; the sampler still draws the others (learning rate, gamma, net_arch, ...).
CHEAP = {"n_steps_pow": 5, "batch_size_pow": 6, "n_epochs": 1}
TIMEOUT_S = 240


def _worker_cmd(storage, study_name, seed, log_folder):
    """One worker: rl-zoo3's script (through ``agents.training.zoo``) with the hyperparameters of
    ``configs/train/ppo_dense.yaml``, searching on PickIsolated-v0."""
    return [sys.executable, "-m", "agents.training.zoo",
            "--train-config", str(ROOT / "configs" / "train" / "ppo_dense.yaml"),
            "--env", "berry_env/PickIsolated-v0", "--gym-packages", "berry_env", "-n", "256",
            "--optimize", "--storage", storage, "--study-name", study_name,
            "--n-trials", str(TRIALS_PER_WORKER), "--n-jobs", "1", "--sampler", "random", "--pruner", "none",
            "--n-evaluations", "1", "--eval-episodes", "2", "--seed", str(seed), "--no-optim-plots",
            "--log-folder", str(log_folder)]


SERVER_STORAGE = os.environ.get("BERRY_OPTUNA_STORAGE")
"""An Optuna storage URL of a database server (e.g. ``postgresql://user@host/db``) to run the same
test against; without it the test runs on a local journal file only."""


def _storage(url_or_path: str):
    """The Optuna storage rl-zoo3 makes of ``--storage url_or_path``."""
    if url_or_path.endswith(".log"):
        return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(url_or_path))
    return url_or_path


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["journal", pytest.param("server", marks=pytest.mark.skipif(
    not SERVER_STORAGE, reason="set BERRY_OPTUNA_STORAGE to a database URL to test a server too"))])
def test_two_rl_zoo3_workers_share_one_optuna_study(tmp_path, backend):
    # rl-zoo3 ends --optimize by writing a report with study.trials_dataframe(), which needs pandas
    assert importlib.util.find_spec("pandas"), "rl-zoo3 --optimize needs pandas (install it with the zoo extra)"
    if backend == "journal":
        storage, study_name = str(tmp_path / "study.log"), "berry-ppo-shared"
    else:  # a server keeps its studies: a fresh name every run
        storage, study_name = SERVER_STORAGE, f"berry-ppo-shared-{uuid.uuid4().hex[:8]}"
    # Create the study once before the workers start; they then load it (two processes that open a
    # fresh database at the same time race to create its tables).  rl-zoo3 maximises the mean
    # evaluation reward.
    study = optuna.create_study(storage=_storage(storage), study_name=study_name, direction="maximize")
    for _ in range(N_WORKERS * TRIALS_PER_WORKER):
        study.enqueue_trial(CHEAP)

    env = dict(os.environ, CI="true", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    procs, logs = [], []  # distinct --seed per worker: rl-zoo3 seeds the sampler with it
    for i in range(N_WORKERS):
        log = tmp_path / f"worker{i}.log"
        with open(log, "w") as out:  # the child keeps its own copy of the descriptor
            procs.append(subprocess.Popen(_worker_cmd(storage, study_name, 1 + i, tmp_path / f"logs{i}"),
                                          cwd=tmp_path, env=env, stdin=subprocess.DEVNULL, stdout=out,
                                          stderr=subprocess.STDOUT))
        logs.append(log)
    try:
        codes = [p.wait(timeout=TIMEOUT_S) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    texts = [log.read_text() for log in logs]
    for code, text in zip(codes, texts):
        assert code == 0, text[-4000:]

    study = optuna.load_study(study_name=study_name, storage=_storage(storage))
    trials = study.trials
    assert len(trials) == N_WORKERS * TRIALS_PER_WORKER
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    assert all(t.state in finished for t in trials), [t.state for t in trials]
    assert any(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    for t in trials:
        assert {k: t.params[k] for k in CHEAP} == CHEAP
        assert {"learning_rate", "one_minus_gamma", "net_arch", "activation_fn"} <= set(t.params)
        assert t.user_attrs["n_steps"] == 2 ** CHEAP["n_steps_pow"]  # set by rl-zoo3's PPO sampler
    assert "agents.training.zoo" in study.user_attrs["command"]  # written by the first worker to load it

    # Which trials each worker ran, from Optuna's own log lines: each ran its --n-trials, the two sets are
    # disjoint and together make up the study, so the workers shared one study and one trial numbering.
    ran = [set(map(int, re.findall(r"Trial (\d+) (?:finished|pruned)", text))) for text in texts]
    assert [len(r) for r in ran] == [TRIALS_PER_WORKER] * N_WORKERS, ran
    assert not ran[0] & ran[1], ran
    assert ran[0] | ran[1] == {t.number for t in trials}
