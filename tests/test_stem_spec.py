"""Shippable picks: the scene's shippable stem (``stem_spec_mm``, 5-15 mm by default), the info it
gives (``stem_in_spec``, ``stem_error_mm``), the reward's optional ``stem`` term, the evaluator's
``shippable_success_rate``, and the controller's stem move on the container camera's D_max."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401
from agents.evaluation import evaluate, markdown_table
from agents.inference.registry import make_policy
from baselines.oracle import OraclePolicy
from berry_env.sim.specs import StemSpec
from berry_env.tasks.pick import STEM_ERROR_SCALE_MM, stem_grade
from berry_env.units import mm

PICK = "berry_env/PickIsolated-v0"


def _oracle_episode(env, seed: int, stem_length: float) -> dict:
    env.reset(seed=seed)
    policy = OraclePolicy(env, stem_length=stem_length)
    for _ in range(300):
        action, _ = policy.predict(None)
        _, _, term, trunc, info = env.step(action)
        if term or trunc:
            return info
    return info


def test_the_spec_grades_a_stem_by_how_far_it_lies_outside():
    spec = StemSpec()
    assert (spec.low, spec.high) == (0.005, 0.015)
    assert stem_grade(0.010, spec) == (True, 0.0)
    assert stem_grade(0.005, spec) == (True, 0.0) and stem_grade(0.015, spec) == (True, 0.0)
    short, long_ = stem_grade(0.003, spec), stem_grade(0.018, spec)
    assert short[0] is False and short[1] == pytest.approx(-2.0)
    assert long_[0] is False and long_[1] == pytest.approx(3.0)
    assert stem_grade(None, spec) == (None, None)
    with pytest.raises(ValueError, match="low <= high"):
        StemSpec(0.02, 0.01)


@pytest.mark.parametrize("stem_mm, in_spec", [(10.0, True), (20.0, False)])
def test_info_says_whether_the_stem_is_shippable_and_is_success_does_not_look(stem_mm, in_spec, make_env):
    env = make_env(PICK, berry_tilt_deg=[0, 0])
    info = _oracle_episode(env, 1, mm(stem_mm))
    assert info["target_cut"] and info["is_success"]  # a success either way
    assert info["stem_in_spec"] is in_spec
    assert info["stem_error_mm"] == pytest.approx(0.0 if in_spec else info["stem_length_mm"] - 15.0)


def test_before_the_cut_there_is_no_stem_to_grade(make_env):
    env = make_env(PICK)
    _, info = env.reset(seed=0)
    assert info["stem_in_spec"] is None and info["stem_error_mm"] is None and info["reward_stem"] == 0.0


def test_the_spec_is_a_validated_gym_make_kwarg(make_env):
    env = make_env(PICK, berry_tilt_deg=[0, 0], stem_spec_mm=[18, 25])
    info = _oracle_episode(env, 1, mm(20))
    assert info["stem_in_spec"] is True
    for bad, match in (([15, 5], "empty range"), ([5, 80], r"outside \[0, 50\]"), ("5-15", r"\[low, high\]")):
        with pytest.raises(ValueError, match=match):
            gym.make(PICK, stem_spec_mm=bad)


def test_the_stem_term_is_off_by_default_and_costs_the_error_when_weighted(make_env):
    plain = _oracle_episode(make_env(PICK, berry_tilt_deg=[0, 0]), 1, mm(20))
    weighted = _oracle_episode(make_env(PICK, berry_tilt_deg=[0, 0], stem_weight=2.0), 1, mm(20))
    assert plain["reward_stem"] == 0.0
    assert weighted["stem_error_mm"] == plain["stem_error_mm"] > 0
    assert weighted["reward_stem"] == pytest.approx(-2.0 * min(plain["stem_error_mm"] / STEM_ERROR_SCALE_MM, 1.0))
    with pytest.raises(ValueError, match="stem_weight"):
        gym.make(PICK, stem_weight=-1.0)


def test_harvest_counts_its_shippable_stems(make_env):
    env = make_env(berry_env.HARVEST_ENV_ID)
    _, info = env.reset(seed=0)
    assert info["stem_in_spec"] is None and info["stems_in_spec"] == 0


def test_the_evaluator_counts_shippable_picks_beside_damage_free_ones():
    inside = evaluate("oracle", PICK, 2, seed=3, env_kwargs={"berry_tilt_deg": [0, 0]})
    outside = evaluate("oracle", PICK, 2, seed=3, env_kwargs={"berry_tilt_deg": [0, 0], "stem_spec_mm": [0, 2]})
    assert inside["damage_free_success_rate"] == outside["damage_free_success_rate"] == 1.0
    assert inside["shippable_success_rate"] == 1.0 and outside["shippable_success_rate"] == 0.0
    assert outside["shippable_success_ci95"][0] == 0.0 and inside["shippable_success_ci95"][1] == 1.0
    assert [r["shippable_success"] for r in outside["episodes_detail"]] == [False, False]
    assert "| shippable success [95 % CI] |" in markdown_table([inside])


def test_the_bottom_view_stem_move_takes_the_container_cameras_d_max():
    """``stem_d_max: bottom_view`` puts the container camera's diameter into Eq. 12 (the first look's
    where it has no recent detection), so the stem move's target height follows it."""
    from baselines.paper_controller import ControllerConfig, PaperController
    from berry_env.observation import CONTAINER_CAMERA, DIAMETER_SCALE

    ctl = PaperController(ControllerConfig.load(stem_d_max="bottom_view"))
    obs = np.zeros(CONTAINER_CAMERA.stop)
    obs[CONTAINER_CAMERA["container_diameter"]] = 0.030 / DIAMETER_SCALE
    obs[CONTAINER_CAMERA["container_hidden"]] = 0.1
    assert ctl.stem_d_max(obs, 0.020) == pytest.approx(0.030)
    obs[CONTAINER_CAMERA["container_hidden"]] = 1.0  # no detection yet
    assert ctl.stem_d_max(obs, 0.020) == 0.020
    assert PaperController(ControllerConfig.load()).stem_d_max(obs, 0.020) == 0.020
    with pytest.raises(ValueError, match="stem_d_max must be one of"):
        ControllerConfig.load(stem_d_max="above")


def test_the_bottom_view_hand_over_needs_the_container_camera(make_env):
    student = str(Path(__file__).resolve().parents[1] / "agents" / "policies" / "student_dense_cameras.zip")
    with pytest.raises(ValueError, match="needs the container camera"):
        make_policy(student, make_env("berry_env/PickDense-v0", obs_mode="camera"), handover="paper_bottom_view")


def test_the_controller_on_both_cameras_reads_the_bottom_view(make_env):
    """``baseline-cameras`` runs on ``obs_mode="cameras"`` (its spec asks for it), searches centred
    on the container camera's detection where it has a recent one, moves its stem on that camera's
    D_max and backs off while both streams are lost; on another observation it is refused by name."""
    from agents.inference.registry import resolve_policy
    from berry_env.observation import CONTAINER_CAMERA, DISPLACEMENT_SCALE

    spec = resolve_policy("baseline-cameras")
    assert spec.env_kwargs == {"obs_mode": "cameras"}
    env = make_env("berry_env/PickDense-v0", obs_mode="cameras")
    ctl = make_policy("baseline-cameras", env)
    assert ctl.bottom_view and ctl.camera_stream and ctl.config.stem_d_max == "bottom_view"
    assert ctl.config.back_off_when_lost_s == 0.5  # the back-off of oracle-cameras
    assert make_policy("baseline", env).config.back_off_when_lost_s == 0.0  # the paper's controller: none
    assert make_policy("baseline-cameras", env, controller_overrides={"stem_d_max": "first_look"}).config.stem_d_max \
        == "first_look"
    obs = np.zeros(CONTAINER_CAMERA.stop)
    obs[CONTAINER_CAMERA["container_displacement"]] = np.array([0.004, -0.002, 0.03]) / DISPLACEMENT_SCALE
    obs[CONTAINER_CAMERA["container_hidden"]] = 0.2
    assert np.allclose(ctl._bottom_view_aim(obs, np.zeros(3)), [0.004, -0.002, 0.03])
    obs[CONTAINER_CAMERA["container_age"]] = 1.0  # a second old: the aim it had
    assert np.array_equal(ctl._bottom_view_aim(obs, np.ones(3)), np.ones(3))
    with pytest.raises(ValueError, match="needs a Pick env with obs_mode='cameras'"):
        make_policy("baseline-cameras", make_env("berry_env/PickDense-v0", obs_mode="camera"))


def test_the_oracle_aimed_by_the_cameras_is_the_camera_students_teacher(make_env):
    from agents.inference.registry import resolve_policy
    from agents.inference.scripted import CAMERAS_ORACLE_OPTIONS
    from agents.training.distill import load_config

    assert resolve_policy("oracle-cameras").env_kwargs == {"obs_mode": "cameras"}
    teacher = load_config(Path(__file__).resolve().parents[1] / "configs" / "distill" / "dagger_realistic_recovery.yaml")
    assert teacher["teacher"] == "oracle" and teacher["teacher_options"] == CAMERAS_ORACLE_OPTIONS
    with pytest.raises(ValueError, match="'oracle-cameras' needs a Pick env with obs_mode='cameras'"):
        make_policy("oracle-cameras", make_env("berry_env/PickDense-v0", obs_mode="camera"))


SHIPPABLE_SHARE = 0.9
"""The least share of a shipped learned policy's damage-free picks that are shippable."""


def test_every_shipped_learned_policy_makes_nine_in_ten_of_its_picks_shippable():
    """The committed bench (``results/bench/bench.json``) runs every shipped SB3 policy
    (``agents/policies/*.zip``), and on each env at least 90 % of each one's damage-free picks are
    shippable (5-15 mm of stem).  A policy that picks none of an env's episodes has nothing to
    grade there."""
    import json

    from agents.inference.registry import shipped_policies

    root = Path(__file__).resolve().parents[1]
    bench = json.loads((root / "results" / "bench" / "bench.json").read_text(encoding="utf-8"))
    shipped = {path.stem for path in shipped_policies()}
    rows = [row for row in bench["rows"] if row["policy"] in shipped]
    assert {row["policy"] for row in rows} == shipped, "the committed bench does not run every shipped policy"
    for row in rows:
        picks = sum(e["damage_free_success"] for e in row["episodes_detail"])
        shippable = sum(e["shippable_success"] for e in row["episodes_detail"])
        assert shippable >= SHIPPABLE_SHARE * picks, (
            f"{row['policy']} on {row['env_id']}: {shippable} shippable of {picks} damage-free picks")
