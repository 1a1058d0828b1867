import gymnasium as gym
import pytest

import berry_env


@pytest.fixture(params=berry_env.ENV_IDS)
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
