"""The platform camera's detection stream (``obs_mode="camera"``): its rate, latency, occlusion by
the gripper, dropout, error model and correlation, and that it leaves everything else as the
default observation mode has it."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401
from berry_env.observation import CAMERA, CAMERA_OBS_SIZE, STATE, decode_camera
from berry_env.perception.camera_stream import STREAM_SIGHT_COLUMNS, STREAM_SIGHT_ROWS, CameraStreamSpec

STILL = np.array([0.0, 0.0, 0.0, -1.0, -1.0], dtype=np.float32)
RISE_OPEN = np.array([0.0, 0.0, 0.5, 0.6, -1.0], dtype=np.float32)


def make(env_id="berry_env/PickDense-v0", **kw):
    """The env with the platform camera's stream under the ideal camera model, whose error model
    these tests check (the realistic model's: ``tests/test_camera_model.py``)."""
    return gym.make(env_id, obs_mode="camera", **{"camera_model": "ideal", **kw})


def test_spaces_and_first_look():
    env = make()
    obs, _ = env.reset(seed=5)
    u = env.unwrapped
    assert env.observation_space.shape == (CAMERA_OBS_SIZE,) == (19,)
    assert env.observation_space.contains(obs)
    cam = decode_camera(obs)
    # the first look is the stream's first detection, reported at the reset with age 0
    assert cam["age"] == 0.0
    np.testing.assert_allclose(cam["displacement"], u.world.mount_position() - u.detection.shoulder_centre, atol=1e-7)
    assert cam["hidden"] == pytest.approx(u.detection.occlusion, abs=1e-7)
    assert u.camera_stream.images == 1
    env.close()


@pytest.mark.parametrize("rate, period", [(20.0, 1), (10.0, 2), (5.0, 4)])
def test_rate(rate, period):
    env = make("berry_env/PickIsolated-v0", camera_rate_hz=rate, camera_latency_s=0.0)
    env.reset(seed=1)
    stream = env.unwrapped.camera_stream
    ages = []
    for k in range(1, 13):
        obs, *_ = env.step(STILL)
        assert stream.images == 1 + k // period
        ages.append(round(decode_camera(obs)["age"] / 0.05))
    # nothing hides an isolated berry from a still gripper far below: each image gives a detection
    assert ages == [k % period for k in range(1, 13)]
    env.close()


def test_rate_and_latency_must_fit_the_control_period():
    with pytest.raises(ValueError, match="rate_hz = 7"):
        make(camera_rate_hz=7.0)
    with pytest.raises(ValueError, match="camera_rate_hz"):
        make(camera_rate_hz=40.0)
    with pytest.raises(ValueError, match="latency_s = 0.03"):
        make(camera_latency_s=0.03)
    with pytest.raises(ValueError, match="camera_max_hidden"):
        make(camera_max_hidden=1.5)
    with pytest.raises(ValueError, match="obs_mode='camera'"):
        gym.make("berry_env/Harvest-v0", obs_mode="camera")


def test_latency():
    env = make("berry_env/PickIsolated-v0", camera_latency_s=0.1)  # 10 Hz: images at steps 2, 4, ...
    env.reset(seed=2)
    stream = env.unwrapped.camera_stream
    seen = []
    for _ in range(10):
        env.step(STILL)
        seen.append(round(stream.latest.image_time, 6))
    # the image of step 2 (0.1 s) is reported at step 4 (0.2 s), and so on
    assert seen == [0.0, 0.0, 0.0, 0.1, 0.1, 0.2, 0.2, 0.3, 0.3, 0.4]
    env.close()


def test_fingers_hide_the_berry_and_the_stream_drops_out():
    """An isolated berry (no fruit or leaf near it): what hides it as the open gripper rises under
    it is the gripper; above ``max_hidden`` the detection stops and its age grows."""
    env = make("berry_env/PickIsolated-v0", camera_latency_s=0.0)
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    stream = u.camera_stream
    assert stream.last_hidden == 0.0
    hidden, ages = [], []
    for _ in range(60):
        obs, _, terminated, truncated, _ = env.step(RISE_OPEN)
        hidden.append(stream.last_hidden)
        ages.append(decode_camera(obs)["age"])
        if terminated or truncated:
            break
    assert max(hidden) > stream.spec.max_hidden
    # the same sight lines with the gripper left out are clear: the fingers and body hid it
    w = u.world
    cam, pts = stream.sight_points(w)
    assert len(pts) == 16 == STREAM_SIGHT_COLUMNS * STREAM_SIGHT_ROWS
    assert w.count_blocked_lines(0, cam, pts, False, leave_filters=True) == 0
    assert w.count_blocked_lines(0, cam, pts, True, leave_filters=True) / len(pts) == pytest.approx(hidden[-1])
    # the first look's way of counting (filters switched) agrees on the same lines
    assert w.count_blocked_lines(0, cam, pts, True) / len(pts) == pytest.approx(hidden[-1])
    first_drop = next(i for i, h in enumerate(hidden) if h > stream.spec.max_hidden)
    assert stream.dropped >= 1
    assert ages[-1] > ages[first_drop] >= 0.0  # no new detection while hidden: the age grows
    assert ages[-1] - ages[-2] == pytest.approx(0.05, abs=1e-6) or ages[-1] == 1.0
    env.close()


def test_max_hidden_zero_drops_every_partly_hidden_image():
    env = make("berry_env/PickDense-v0", camera_max_hidden=0.0, camera_latency_s=0.0)
    env.reset(seed=4)
    stream = env.unwrapped.camera_stream
    for _ in range(20):
        env.step(STILL)
    hidden_images = stream.images - 1
    if stream.last_hidden > 0.0:  # a dense target is partly hidden: every image dropped
        assert stream.dropped == hidden_images
        assert stream.latest.image_time == 0.0
    env.close()


def test_error_scales_with_the_hidden_fraction_and_continues_the_first_look():
    """With a correlation time far longer than the episode, the error process stands still: every
    detection's error is the first look's standard-normal error times sigma(hidden)."""
    env = make("berry_env/PickDense-v0", camera_correlation_time_s=1e9, camera_latency_s=0.0, camera_max_hidden=1.0)
    env.reset(seed=6)
    u = env.unwrapped
    scene, w, stream = u.world.scene, u.world, u.camera_stream

    def sigma(h):
        return scene.detection_sigma + scene.detection_occlusion_sigma * h

    z0 = (u.detection.shoulder_centre - w.fruit_shoulder_centre(0)) / sigma(u.detection.occlusion)
    seen_hidden = set()
    for _ in range(40):
        env.step(RISE_OPEN)
        if stream.latest.image_time == w.sim_time:  # an image this step
            z = (stream.latest.shoulder_centre - w.fruit_shoulder_centre(0)) / sigma(stream.latest.hidden)
            np.testing.assert_allclose(z, z0, atol=1e-4)  # sqrt(1 - rho^2) = 1.4e-5 of fresh noise
            seen_hidden.add(round(stream.latest.hidden, 3))
    assert len(seen_hidden) >= 3  # the hidden fraction changed as the gripper rose
    env.close()


def _standard_errors(correlation_time_s, episodes=12, steps=120):
    """Per-image standard-normal errors (x axis) of a still scene: an isolated berry, the gripper
    far below it (hidden fraction 0), one list per episode."""
    env = make("berry_env/PickIsolated-v0", camera_correlation_time_s=correlation_time_s, camera_latency_s=0.0)
    runs = []
    for ep in range(episodes):
        env.reset(seed=100 + ep)
        u = env.unwrapped
        scene, w, stream = u.world.scene, u.world, u.camera_stream
        errors = []
        for _ in range(steps):
            env.step(STILL)
            if stream.latest.image_time == w.sim_time:
                assert stream.latest.hidden == 0.0
                errors.append((stream.latest.shoulder_centre[0] - w.fruit_shoulder_centre(0)[0]) / scene.detection_sigma)
        runs.append(np.array(errors))
    env.close()
    return runs


@pytest.mark.slow
def test_error_is_correlated_in_time():
    runs = _standard_errors(0.3)
    pairs = np.concatenate([np.stack([r[:-1], r[1:]], axis=1) for r in runs])
    values = np.concatenate(runs)
    rho = math.exp(-0.1 / 0.3)  # one image every 0.1 s
    assert np.corrcoef(pairs[:, 0], pairs[:, 1])[0, 1] == pytest.approx(rho, abs=0.08)
    assert values.std() == pytest.approx(1.0, abs=0.15)  # unit variance: sigma is the error's std
    white = _standard_errors(1e-3)
    pairs = np.concatenate([np.stack([r[:-1], r[1:]], axis=1) for r in white])
    assert abs(np.corrcoef(pairs[:, 0], pairs[:, 1])[0, 1]) < 0.1


def test_deterministic_and_leaves_the_default_episode_alone():
    """The same seed and actions give the same bits; the first 13 values (the scene, the first
    look, the IR noise) are those of the default observation mode."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (80, 5)).astype(np.float32)
    actions[:, 4] = -1.0

    def run(obs_mode):
        env = gym.make("berry_env/PickDense-v0", obs_mode=obs_mode)
        out = [env.reset(seed=11)[0]]
        for a in actions:
            obs, _, terminated, truncated, _ = env.step(a)
            out.append(obs)
            if terminated or truncated:
                break
        env.close()
        return np.array(out)

    a, b, default = run("camera"), run("camera"), run("default")
    assert a.tobytes() == b.tobytes()
    assert a[:, : STATE.size].tobytes() == default.tobytes()
    assert np.any(a[:, CAMERA["camera_displacement"]] != a[:, STATE["displacement"]])  # the stream moved on


def test_spec_checks():
    with pytest.raises(ValueError, match="correlation_time_s"):
        CameraStreamSpec(correlation_time_s=0.0)
    with pytest.raises(ValueError, match="rate_hz = 0.3"):
        CameraStreamSpec(rate_hz=0.3).period_steps(0.07)
    with pytest.raises(ValueError, match="max_hidden"):
        CameraStreamSpec(max_hidden=-0.1)
    assert CameraStreamSpec().period_steps(0.05) == 2
    assert CameraStreamSpec().latency_steps(0.05) == 2
