"""A learned approach handed over to the paper's alignment and cut (agents/inference/handover.py): the
controller's swallow test is its own end of the search; the hand-over happens at the first step
the fingers are open and the berry swallowed, never with the fingers near closed, and the inner
policy is not asked again; an episode repeated is the same bits; a student's saved config and the
``handover`` option choose it, and a bad value is an error naming it."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401
from agents.inference.history import HistoryPolicy
from agents.evaluation import run_episode
from agents.inference.handover import MIN_OPEN_SERVO, PaperHandover
from agents.inference.registry import make_policy
from baselines import PaperController, Phase
from berry_env.observation import decode_observation

ROOT = Path(__file__).resolve().parents[1]
STUDENT = str(ROOT / "agents" / "policies" / "student_dense_cameras.zip")
ENV = "berry_env/PickIsolated-v0"
SEED = 2_000_000  # a PickIsolated bench seed the paper's controller picks


class Counting:
    """A policy that counts its calls and records the phase of the controller it wraps."""

    def __init__(self, inner) -> None:
        self.inner, self.calls, self.phases = inner, 0, []

    def reset(self, index: int = 0) -> None:
        self.inner.reset(index)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        action = self.inner.predict(observation)
        self.phases.append(self.inner.phase(0))
        return action


def test_swallowed_is_the_controllers_own_end_of_search():
    env = gym.make(ENV)
    try:
        ctl = make_policy("baseline", env)
        obs, _ = env.reset(seed=SEED)
        ctl.reset(0)
        searching = []  # (swallowed before the step, the step ended the search by a swallow)
        for _ in range(300):
            before, swallowed = ctl.phase(0), ctl.swallowed(obs)
            action, _ = ctl.predict(obs)
            if before == Phase.SEARCH:
                searching.append((swallowed, ctl.phase(0) == Phase.ALIGN))
                if ctl.phase(0) != Phase.SEARCH:
                    break
            obs, _, terminated, truncated, _ = env.step(action)
            assert not (terminated or truncated)
    finally:
        env.close()
    assert len(searching) > 5
    assert searching[-1] == (True, True)
    assert all(s == (False, False) for s in searching[:-1])


def test_hands_over_at_the_first_swallow_and_then_the_controller_alone_picks():
    """The paper's controller as the inner policy: the hand-over comes on the step its search ends
    in a swallow; after it the inner policy is not asked and the second controller aligns, moves
    the stem and cuts: the berry is picked without damage."""
    env = gym.make(ENV)
    try:
        inner = Counting(make_policy("baseline", env))
        ctl = make_policy("baseline", env)
        policy = PaperHandover(inner, ctl)
        obs, _ = env.reset(seed=SEED)
        policy.reset()
        handed, ctl_phases = [], []
        for _ in range(300):
            action, _ = policy.predict(obs)
            handed.append(policy.handed_over)
            ctl_phases.append(ctl.phase(0))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    finally:
        env.close()
    first = handed.index(True)
    assert inner.calls == first + 1  # asked up to the hand-over step, never after
    assert inner.phases[first] == Phase.ALIGN and all(p != Phase.ALIGN for p in inner.phases[:first])
    assert all(handed[first:])
    assert ctl_phases[first] == Phase.ALIGN and ctl_phases[-1] == Phase.CUT and Phase.STEM in ctl_phases
    assert terminated and info["is_success"]  # the target alone cut, nothing damaged


class AlwaysSwallowed(PaperController):
    def swallowed(self, observation) -> bool:
        return True


class ShutThenOpen:
    """Holds still with the fingers shut for ``shut_steps``, then opens them fully."""

    def __init__(self, shut_steps: int) -> None:
        self.shut_steps, self.step = shut_steps, 0

    def reset(self, index: int = 0) -> None:
        self.step = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.step += 1
        action = np.zeros(5, dtype=np.float32)
        action[3] = -1.0 if self.step <= self.shut_steps else 1.0
        action[4] = -1.0
        return action, state


def test_no_hand_over_with_the_fingers_near_shut():
    """Even where the swallow test says yes at every step, the hand-over waits for the servo to
    read at least MIN_OPEN_SERVO (5 degrees)."""
    env = gym.make(ENV)
    try:
        inner = env.unwrapped
        ctl = AlwaysSwallowed(geometry=inner.geometry, ir_spec=inner.ir_spec,
                              calibration=inner.ir_sensors.calibration)
        policy = PaperHandover(ShutThenOpen(20), ctl)
        obs, _ = env.reset(seed=SEED)
        policy.reset()
        servo = []
        for _ in range(60):
            servo.append(decode_observation(obs, inner.ir_spec, inner.geometry)["servo_angle"])
            action, _ = policy.predict(obs)
            if policy.handed_over:
                break
            obs, *_ = env.step(action)
    finally:
        env.close()
    assert policy.handed_over
    assert len(servo) > 21  # not during the 20 shut steps
    assert servo[-1] >= MIN_OPEN_SERVO and all(s < MIN_OPEN_SERVO for s in servo[:-1])
    assert math.degrees(MIN_OPEN_SERVO) == pytest.approx(5.0)


def test_a_repeated_episode_is_the_same_bits():
    env = gym.make(ENV, obs_mode="cameras")
    try:
        policy = make_policy(STUDENT, env, handover="paper")
        first = run_episode(env, policy, SEED)
        second = run_episode(env, policy, SEED)
    finally:
        env.close()
    assert first["episode_hash"] == second["episode_hash"] and first["damage_free_success"]


def test_the_saved_config_and_the_option_choose_the_hand_over():
    env = gym.make(ENV, obs_mode="cameras")
    try:
        assert isinstance(make_policy(STUDENT, env), PaperHandover)  # the shipped student's config
        assert isinstance(make_policy(STUDENT, env, handover="paper"), PaperHandover)
        assert isinstance(make_policy(STUDENT, env, handover="none"), HistoryPolicy)
        with pytest.raises(ValueError, match="'sideways'"):
            make_policy(STUDENT, env, handover="sideways")
        with pytest.raises(ValueError, match="handover is an option of a berry distill student"):
            make_policy(str(ROOT / "tests" / "data" / "policies" / "ppo_dense_residual.zip"), env, handover="paper")
        with pytest.raises(ValueError, match="handover"):
            make_policy("baseline", env, handover="paper")
    finally:
        env.close()


def test_hand_over_acts_on_one_observation_at_a_time():
    env = gym.make(ENV, obs_mode="cameras")
    try:
        policy = make_policy(STUDENT, env, handover="paper")
        obs, _ = env.reset(seed=SEED)
        with pytest.raises(ValueError, match=r"one observation at a time, got shape \(2, "):
            policy.predict(np.stack([obs, obs]))
    finally:
        env.close()


def test_a_distillation_with_hand_over_saves_it_with_the_student(tmp_path):
    """``handover: paper`` in a ``berry distill`` config is saved beside each round's model, which
    then loads (and was evaluated held out) handed over; a bad value is an error naming it."""
    import yaml

    from agents.training import distill

    cfg = {"env_id": ENV, "env_kwargs": {"obs_mode": "camera"}, "teacher": "oracle", "history": 2,
           "net_arch": [8], "rounds": 1, "episodes_per_round": 1, "eval_episodes": 1, "eval_workers": 1,
           "epochs": 1, "seed": 7, "handover": "paper", "out_dir": str(tmp_path / "run")}
    path = tmp_path / "d.yaml"
    path.write_text(yaml.safe_dump(cfg))
    run = distill.distill(distill.load_config(path), progress_bar=False, log=lambda *_: None)
    saved = yaml.safe_load((run / "round_0" / "config.yaml").read_text())
    assert saved["handover"] == "paper"
    env = gym.make(ENV, obs_mode="camera")
    try:
        assert isinstance(make_policy(str(run / "round_0" / "model.zip"), env), PaperHandover)
    finally:
        env.close()
    path.write_text(yaml.safe_dump({**cfg, "handover": "sideways"}))
    with pytest.raises(ValueError, match="handover must be one of .*'sideways'"):
        distill.load_config(path)
