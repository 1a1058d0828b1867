"""The registered environments against Gymnasium's and SB3's checkers, and the env contract."""

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pybullet
import pytest
from gymnasium.utils.env_checker import check_env, env_render_passive_checker

import berry_env
from berry_env.tasks.pick import REWARD_TERMS

INFO_KEYS = {"is_success", "target_cut", "damaged", "wrong_berries", "stem_length_mm", "stem_in_spec",
             "sim_time_s"} | {
    f"reward_{t}" for t in REWARD_TERMS
}


def test_ids_are_registered():
    assert berry_env.ENV_IDS == (
        "berry_env/PickIsolated-v0",
        "berry_env/PickCluster-v0",
        "berry_env/PickDense-v0",
        "berry_env/Harvest-v0",
    )
    for env_id in berry_env.ENV_IDS:
        assert env_id in gym.registry


def _step_some(env, n, seed=3):
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(n):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()


@pytest.mark.parametrize("obs_mode", ["default", "privileged", "depth", "camera", "cameras"])
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id, obs_mode, make_env):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    if env_id == berry_env.HARVEST_ENV_ID and obs_mode != "default":
        pytest.skip("Harvest-v0 has only the default observation")
    env = make_env(env_id, obs_mode=obs_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        # determinism must also hold on an env that has been stepped before
        _step_some(env, 25)
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_harvest_info_and_spaces(make_env):
    env = make_env(berry_env.HARVEST_ENV_ID)
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (7,) and obs.shape == (15,)
    assert info["targets"] >= 3 and info["berries_picked"] == 0
    for key in ("in_punnet", "picking_time_s", "empty_time_s", "is_success", "sim_time_s"):
        assert key in info


def test_rgb_array_render(env_id, make_env):
    env = make_env(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env_render_passive_checker(env.unwrapped)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (240, 320, 3)
    assert frame.std() > 5  # not a blank image
    assert env.unwrapped.metadata["render_fps"] == pytest.approx(20.0)
    assert make_env(env_id).unwrapped.render_mode is None


@pytest.mark.parametrize("env_id", berry_env.PICK_ENV_IDS)
def test_info_on_every_step(env_id, make_env):
    env = make_env(env_id)
    _, info = env.reset(seed=0)
    assert INFO_KEYS <= set(info)
    for _ in range(10):
        _, reward, term, _, info = env.step(env.action_space.sample())
        assert INFO_KEYS <= set(info)
        assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in REWARD_TERMS))
        if term:
            break


_FRESH = """
import hashlib, numpy as np, gymnasium as gym, berry_env
env = gym.make({env_id!r})
obs, _ = env.reset(seed=11)
rng = np.random.default_rng(5)
h = hashlib.sha256(obs.tobytes())
n = env.action_space.shape[0]
for _ in range(60):
    a = rng.uniform(-1, 1, n).astype(np.float32); a[4:] = -1
    obs, r, term, trunc, info = env.step(a)
    h.update(obs.tobytes()); h.update(np.float64(r).tobytes())
print(h.hexdigest())
"""


def test_same_seed_same_episode_in_fresh_processes(env_id):
    code = _FRESH.format(env_id=env_id)
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True) for _ in range(2)]
    digests = [r.stdout.strip().splitlines()[-1] for r in runs]
    assert digests[0] == digests[1]


def _trajectory(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs.copy()]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs.copy())
    return np.array(out)


def test_two_envs_in_one_process_do_not_interact(make_env):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (40, 5)).astype(np.float32)
    actions[:, 4] = -1
    a = make_env("berry_env/PickDense-v0")
    alone = _trajectory(a, 4, actions)
    b = make_env("berry_env/PickCluster-v0")
    a.reset(seed=4)
    b.reset(seed=9)
    together = [a.unwrapped.observation().copy()]
    for act in actions:
        together.append(a.step(act)[0].copy())
        b.step(np.append(-act[:4], -1.0).astype(np.float32))
    np.testing.assert_array_equal(alone, np.array(together))


def test_reset_after_steps_replays_exactly(make_env):
    env = make_env("berry_env/PickDense-v0")
    actions = np.random.default_rng(1).uniform(-1, 1, (30, 5)).astype(np.float32)
    actions[:, 4] = -1
    first = _trajectory(env, 2, actions)
    _step_some(env, 50, seed=7)
    np.testing.assert_array_equal(first, _trajectory(env, 2, actions))


def _episode_digest(env, seed):
    """Run one episode of seeded actions that move up into the cluster with the fingers open and end
    with a cut (Pick), or uniform actions (Harvest); every observation and reward, as bytes."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs.tobytes()]
    n = env.action_space.shape[0]
    for t in range(120):
        a = rng.uniform(-1, 1, n).astype(np.float32)
        if n == 5:
            a[2], a[3], a[4] = 0.6, 0.8 if t > 10 else -1.0, 1.0 if t == 119 else -1.0
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs.tobytes() + np.float64(r).tobytes())
        if term or trunc:
            break
    return b"".join(out)


@pytest.mark.parametrize("env_id", berry_env.ENV_IDS)
def test_an_episode_does_not_depend_on_the_episodes_before_it(env_id, make_env):
    """The world reuses its bodies from episode to episode; an episode must be bit-identical whether
    it runs in a fresh env or after others (with contacts, cuts and torn peduncles) in the same one."""
    fresh = _episode_digest(make_env(env_id), 7)
    used = make_env(env_id)
    for seed in (1, 2, 3):
        _episode_digest(used, seed)
    assert _episode_digest(used, 7) == fresh


def test_close_is_idempotent_and_frees_the_client():
    env = gym.make("berry_env/PickIsolated-v0")
    env.reset(seed=0)
    cid = env.unwrapped.world.client._client if env.unwrapped.world.client._client >= 0 else None
    client_id = env.unwrapped.world.client
    env.close()
    env.close()
    assert env.unwrapped.world.closed
    if cid is not None:
        assert not pybullet.isConnected(physicsClientId=cid)
    del client_id


def test_pickles_by_rebuilding(make_env):
    env = make_env("berry_env/PickCluster-v0", neighbours=[3, 3], reward_type="sparse")
    obs, _ = env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    try:
        obs2, _ = clone.reset(seed=5)
        np.testing.assert_array_equal(obs, obs2)
        assert len(clone.world.berries) == 4
        assert clone.sparse
    finally:
        clone.close()


def _random_steps_stay_finite_and_in_the_world(env_id, make_env, steps: int) -> None:
    env = make_env(env_id)
    env.reset(seed=123)
    env.action_space.seed(123)
    world = env.unwrapped.world
    for i in range(steps):
        obs, reward, term, trunc, _ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if i % 50 == 0 or term or trunc:
            assert world.bodies_inside_world(), f"a body left the world at step {i}"
        if term or trunc:
            env.reset()


@pytest.mark.slow
def test_ten_thousand_random_steps_stay_finite_and_in_the_world(env_id, make_env):
    # Harvest: 2000 steps (a random action empties the container, a 4 s trip, one step in four)
    _random_steps_stay_finite_and_in_the_world(env_id, make_env, 2_000 if env_id == berry_env.HARVEST_ENV_ID else 10_000)


def test_random_steps_stay_finite_and_in_the_world(env_id, make_env):
    """The smallest case of the ten thousand steps: 300 steps, an episode's time limit."""
    _random_steps_stay_finite_and_in_the_world(env_id, make_env, 300)
