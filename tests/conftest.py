from pathlib import Path

import gymnasium as gym
import pytest

import berry_env


FAST_TIER_ENV_IDS = ("berry_env/PickDense-v0", berry_env.HARVEST_ENV_ID)
"""The env ids the fast tier (``-m "not slow"``) runs an ``env_id`` test on: one of each env class,
the Pick one on its densest scene; the full suite runs every id."""


@pytest.fixture(params=[env if env in FAST_TIER_ENV_IDS else pytest.param(env, marks=pytest.mark.slow)
                        for env in berry_env.ENV_IDS])
def env_id(request):
    return request.param


@pytest.fixture
def make_env():
    made = []

    def _make(env_id, **kwargs):
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()


@pytest.fixture
def berry_user_error(capsys, monkeypatch):
    """A function that runs ``berry`` with ``argv`` and checks that it answers as a user error
    does: exit status 2, no traceback, one line (or argparse's usage and one line), the line
    ``berry ...: error: ...``; it returns that line."""
    from berry_cli import cli

    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)

    def run(argv: list[str]) -> str:
        try:
            status = cli.main(argv)
        except SystemExit as exc:  # argparse's own usage errors
            status = exc.code
        err = capsys.readouterr().err
        assert status == 2, err
        assert "Traceback" not in err
        # what a terminal shows: each line from its last carriage return (a progress bar's own
        # line is cleared so before the error is written)
        lines = [line.rsplit("\r", 1)[-1].strip() for line in err.splitlines()]
        lines = [line for line in lines if line]
        assert lines[-1].startswith("berry") and ": error: " in lines[-1], err
        assert len(lines) == 1 or lines[0].startswith("usage:"), err  # one line, or argparse's usage and one line
        return lines[-1]

    return run


@pytest.fixture
def assert_same_dataset():
    """A function that checks that two ``berry collect`` folders hold the same dataset: every
    episode's observations, actions, rewards, terminations, truncations and infos, the episodes'
    metadata, and the dataset's metadata but for its id, command and size; it returns the first's
    episodes and their metadata.  Skips where Minari is not installed."""
    minari = pytest.importorskip("minari")
    import numpy as np

    def check(first, second) -> tuple[list, list[dict]]:
        one, two = (minari.MinariDataset(Path(folder) / "data") for folder in (first, second))
        episodes = [list(d.iterate_episodes()) for d in (one, two)]
        metadata = [list(d.storage.get_episode_metadata(range(len(d)))) for d in (one, two)]
        assert metadata[0] == metadata[1]
        for a, b in zip(*episodes, strict=True):
            for field in ("observations", "actions", "rewards", "terminations", "truncations"):
                assert np.array_equal(getattr(a, field), getattr(b, field)), field
            assert a.infos.keys() == b.infos.keys()
            for key in a.infos:
                assert np.array_equal(a.infos[key], b.infos[key]), key
        skip = {"dataset_id", "command", "dataset_size"}
        assert {k: v for k, v in one.storage.metadata.items() if k not in skip} == \
            {k: v for k, v in two.storage.metadata.items() if k not in skip}
        return episodes[0], metadata[0]

    return check
