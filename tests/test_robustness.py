"""The perturbation suite: its axes' nominal levels are the shipped configs' values, every level
is a valid ``gym.make`` kwarg, the domain randomisation stays between nominal and the realistic
ends, and ``berry robustness`` writes its table, JSON and plot with paired tests."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401
from agents.evaluation import robustness
from agents.evaluation.perturbations import AXES, BEYOND, NOMINAL, REALISTIC, axis, randomisation
from berry_env import config as cfgmod
from berry_env.envs.base import physics_specs

GROUPS = {"sensing", "plant", "actuation"}


def _nominal_values() -> dict:
    """Every key's value in PickDense's shipped configuration (scene, sensors, physics specs)."""
    mount, servo, materials = physics_specs({})
    physics = {"berry_density_kg_m3": materials.berry_density, "berry_friction": materials.friction,
               "stem_holding_force_n": materials.stem_holding_force, "stem_damping_per_s": materials.stem_damping,
               "servo_speed_deg_s": float(np.degrees(servo.max_speed)),
               "mount_acceleration_m_s2": mount.max_acceleration}
    return {**cfgmod.load_scene("pick_dense"), **cfgmod.load_sensor(), **physics}


@pytest.mark.parametrize("a", AXES, ids=lambda a: a.name)
def test_an_axis_starts_at_the_shipped_value_and_moves_away_from_it(a):
    nominal = _nominal_values()[a.key]
    level = a.levels[NOMINAL]
    assert (list(level) if isinstance(level, tuple) else level) == pytest.approx(nominal), a.key
    assert a.group in GROUPS and a.why
    assert len(a.levels) == 3 and a.levels[REALISTIC] != a.levels[NOMINAL] != a.levels[BEYOND]


@pytest.mark.parametrize("a", AXES, ids=lambda a: a.name)
def test_every_level_is_a_valid_kwarg(a):
    for level in (REALISTIC, BEYOND):
        env = gym.make("berry_env/PickDense-v0", obs_mode="cameras", **a.kwargs(level))
        env.reset(seed=0)
        env.step(np.zeros(5, dtype=np.float32))
        env.close()


def test_the_suite_covers_the_named_factors():
    keys = {a.key for a in AXES}
    for key in ("camera_hand_eye_sigma_mm", "detection_sigma_mm", "camera_latency_s", "camera_rate_hz",
                "camera_gate_mm", "camera_score_sigma", "arm_sigma_mm", "read_noise", "sunlight",
                "ripe_diameter_mean_mm", "berry_density_kg_m3", "stem_length_mm", "stem_holding_force_n",
                "berry_friction", "leaves", "neighbours", "neighbour_distance_mm", "mount_acceleration_m_s2",
                "servo_speed_deg_s"):
        assert key in keys
    with pytest.raises(ValueError, match="unknown perturbation axis 'colour'"):
        axis("colour")


def test_randomisation_stays_between_nominal_and_the_realistic_end_and_is_seeded():
    draws = [randomisation(np.random.default_rng(s)) for s in range(200)]
    assert randomisation(np.random.default_rng(3)) == draws[3]
    per_episode = [a for a in AXES if a.per_episode]
    assert {a.key for a in per_episode} == set(draws[0])
    assert "read_noise" not in draws[0] and "berry_friction" not in draws[0]  # gym.make kwargs only
    for a in per_episode:
        lo, hi = a.levels[NOMINAL], a.levels[REALISTIC]
        values = [d[a.key] for d in draws]
        if a.discrete:
            assert set(values) == {lo, hi}
            continue
        for v in values:
            ends = zip(lo, hi, v) if isinstance(lo, tuple) else [(lo, hi, v)]
            for a_end, b_end, x in ends:
                assert min(a_end, b_end) - 1e-9 <= x <= max(a_end, b_end) + 1e-9, (a.key, v)
    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras")
    for s in range(3):
        env.reset(seed=s, options=draws[s])  # every draw is a valid reset option
    env.close()


@pytest.mark.slow
def test_berry_robustness_writes_its_table_json_and_plot(tmp_path):
    out = tmp_path / "suite"
    result = robustness.run(("baseline",), episodes=2, workers=1, out=out, axes=["leaves"], progress=False)
    for name in ("robustness.md", "robustness.json", "robustness.png"):
        assert (out / name).is_file()
    saved = json.loads((out / "robustness.json").read_text())
    assert [r["policy"] for r in saved["rows"]] == ["baseline"]
    row = result["rows"][0]
    assert [lv["level"] for lv in row["levels"]] == [REALISTIC, BEYOND]
    level = row["levels"][0]
    assert level["drop_points"] == pytest.approx(
        100 * (row["nominal"]["damage_free_success_rate"] - level["damage_free_success_rate"]))
    assert set(level["vs_nominal"]) == {"key", "only_policy", "only_reference", "p_value"}
    assert [e["seed"] for e in level["episodes_detail"]] == [robustness.ROBUSTNESS_SEED, robustness.ROBUSTNESS_SEED + 1]
    text = (out / "robustness.md").read_text()
    assert "mean drop at the realistic ends" in text and "`leaves` = [4, 6]" in text
    # --add keeps the rows there and runs only the new policy; another run's settings are refused
    added = robustness.run(("baseline", "random"), episodes=2, workers=1, out=out, axes=["leaves"], progress=False,
                           add=True)
    assert [r["policy"] for r in added["rows"]] == ["baseline", "random"]
    assert added["rows"][0] == json.loads(json.dumps(row))
    with pytest.raises(ValueError, match="--add/--include"):
        robustness.run(("oracle",), episodes=3, workers=1, out=out, axes=["leaves"], progress=False, add=True)


@pytest.mark.slow
def test_settings_in_one_pool_give_the_runs_of_one_evaluate_each():
    """``evaluate_settings`` with 2 workers (every setting's chunks in one pool) gives, setting by
    setting, the summary that ``evaluate`` gives in this process."""
    from agents.evaluation.evaluator import evaluate, evaluate_settings

    settings = [{}, {"camera_latency_s": 0.3}, {"leaves": [4, 6]}]
    pooled = evaluate_settings("baseline-cameras", "berry_env/PickCluster-v0", 3, 40, 2, settings)
    alone = [evaluate("baseline-cameras", "berry_env/PickCluster-v0", 3, 40, 1, env_kwargs=s) for s in settings]
    assert pooled == alone
    assert pooled[0]["episodes_detail"] != pooled[2]["episodes_detail"]
    with pytest.raises(ValueError, match="at least one setting"):
        evaluate_settings("baseline", "berry_env/PickCluster-v0", 3, 40, 2, [])
