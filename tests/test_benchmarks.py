"""The speed benchmarks run end to end (tiny runs: the figures themselves come from full runs,
see benchmarks/README.md) and print every table they promise."""

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _benchmark(name: str):
    """The module of ``benchmarks/NAME.py``, imported as a script run from that folder would."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


def _run(script: str, *args: str, tmp_path: Path) -> tuple[str, dict]:
    out = tmp_path / "figures.json"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args, "--json", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout, json.loads(out.read_text())


@pytest.mark.slow
def test_env_speed_measures_every_id_in_rounds(tmp_path):
    import berry_env

    text, figures = _run("env_speed.py", "--steps", "40", "--resets", "2", "--rounds", "2", tmp_path=tmp_path)
    measured = {r["env_id"] for r in figures["rows"]}
    assert set(berry_env.ENV_IDS) | {"berry_env/PickDense-v0 obs_mode=camera",
                                     "berry_env/PickDense-v0 obs_mode=cameras"} <= measured
    for r in figures["rows"]:
        # Panda runs again before each berry row (two per id, and two each for PickDense with the
        # camera stream and with both cameras: with and without the cut) in each round
        runs = 2 * 2 * (len(berry_env.ENV_IDS) + 2) if r["env_id"].startswith("Panda") else 2
        if not r["env_id"].startswith("Panda") and "vs_panda_rounds" in r:
            assert len(r["vs_panda_rounds"]) == 2
        assert len(r["steps_per_s_rounds"]) == runs and r["steps_per_s"] > 0 and r["reset_ms"] > 0
    assert {r["env_id"] for r in figures["sleeping"]} == {"berry_env/Harvest-v0", "berry_env/PickDense-v0"}
    assert all(r["sleeping_us"] > 0 and r["awake_us"] > 0 for r in figures["sleeping"])
    assert "| part | us per step | share |" in text
    assert "obs_mode=cameras, one motion step" in text and figures["profile_cameras_us_per_step"]["rayTestBatch"] > 0
    assert len(figures["ray_cost_us"]) == 6 and all(v > 0 for v in figures["ray_cost_us"].values())
    assert "berry stability" in text


@pytest.mark.slow
def test_vec_scaling_measures_the_vector_envs_and_the_machine(tmp_path):
    text, figures = _run("vec_scaling.py", "--env", "berry_env/PickIsolated-v0", "--steps", "40", "--warmup", "5",
                         "--repeats", "1", tmp_path=tmp_path)
    kinds = {(r["vector_env"], r["workers"]) for r in figures["rows"]}
    assert {("AsyncVectorEnv", 2), ("SubprocVecEnv", 2), ("SyncVectorEnv", 1), ("DummyVecEnv", 1),
            ("AsyncVectorEnv, polling", 2), ("SubprocVecEnv, polling", 2)} <= kinds
    assert [r["processes"] for r in figures["independent_processes"]] == [1, 2]
    assert all(r["steps_per_s"] > 0 for r in figures["independent_processes"])
    idle = figures["step_after_idle"][0]
    assert idle["back_to_back_us"] > 0 and idle["after_idle_us"] > 0
    assert "independent processes" in text and "after sleeping" in text


@pytest.mark.slow
def test_outcome_noise_runs_the_controller_plain_through_the_residual_path_and_with_noise(tmp_path):
    text, figures = _run("outcome_noise.py", "--episodes", "3", "--noise-seeds", "1", "--sigma", "0.5",
                         "--measure-episodes", "1", "--workers", "2", tmp_path=tmp_path)
    plain, zero, noisy = figures["runs"]
    assert plain["sigma"] is None and zero["sigma"] == 0.0 and noisy["sigma"] == 0.5
    # the residual path with no correction is the controller, episode for episode
    assert zero["episodes_differing"] == 0 and zero["damage_free"] == plain["damage_free"]
    assert zero["vs_base"]["only_policy"] == zero["vs_base"]["only_reference"] == 0
    # half the correction range of noise changes the episodes
    assert noisy["episodes_differing"] > 0
    c = noisy["vs_base"]
    assert c["only_policy"] - c["only_reference"] == noisy["damage_free"] - plain["damage_free"]
    assert {s["policy"] for s in figures["corrections"]} == {"ppo_dense_residual", "tqc_dense_residual"}
    assert all(s["mean_abs_correction"] > 0 and s["steps"] > 0 for s in figures["corrections"])
    assert "| run | damage-free | vs the controller, paired |" in text


@pytest.mark.slow
def test_outcome_noise_runs_the_oracle_as_the_base(tmp_path):
    text, figures = _run("outcome_noise.py", "--base", "oracle", "--scale", "0.2", "--episodes", "2",
                         "--noise-seeds", "1", "--sigma", "0.5", "--measure", "--workers", "2", tmp_path=tmp_path)
    plain, zero, noisy = figures["runs"]
    assert plain["run"] == "the oracle" and zero["episodes_differing"] == 0
    assert zero["damage_free"] == plain["damage_free"] and noisy["episodes_differing"] > 0
    assert figures["corrections"] == []  # --measure with no model: nothing measured
    assert "| run | damage-free | vs the oracle, paired |" in text and "--base oracle --scale 0.2" in text


@pytest.mark.slow
def test_oracle_failures_classifies_the_camera_teachers_misses_and_pairs_its_variants(tmp_path):
    """``--oracle cameras``: the camera student's teacher, its twin aimed by the true target, and one
    variant, on four validation episodes; the recording teacher plays the registered
    ``oracle-cameras``'s episodes to the bit."""
    import gymnasium as gym

    from agents.evaluation import run_episode
    from agents.inference.registry import make_policy

    text, figures = _run("oracle_failures.py", "--episodes", "4", "--oracle", "cameras", "--variants",
                         "late-opening", "--workers", "2", tmp_path=tmp_path)
    assert figures["oracle"] == "cameras"
    oracle = figures["oracle_records"]
    assert [r["seed"] for r in oracle] == [3_000_000 + k for k in range(4)]
    picks = sum(r["damage_free_success"] for r in oracle)
    assert figures["oracle_damage_free"] == picks
    # every miss is in exactly one class, a pick in none
    assert sum(c["episodes"] for c in figures["misses"]) == 4 - picks
    assert all((r["miss"] is None) == r["damage_free_success"] for r in oracle)
    backing = [r for r in oracle if r["backoffs"]]
    assert figures["episodes_backing_off"] == len(backing)
    assert figures["backing_off_damage_free"] == sum(r["damage_free_success"] for r in backing)
    # the truth-aimed twin picks a class's episodes at most as often as they occur
    assert 0 <= figures["truth_aimed_damage_free"] <= 4
    assert all(0 <= c["truth_aimed_picked"] <= c["episodes"] for c in figures["misses"])
    (late,) = figures["variants"]
    c = late["vs_oracle"]
    assert late["variant"] == "late-opening" and c["only_policy"] - c["only_reference"] == late["damage_free"] - picks
    assert sum(late["misses"].values()) == 4 - late["damage_free"]
    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras")
    try:
        plain = run_episode(env, make_policy("oracle-cameras", env), 3_000_000)
    finally:
        env.close()
    assert plain["episode_hash"] == oracle[0]["episode_hash"]
    assert "| miss | episodes | back-offs started, median | aimed by the truth, picked |" in text
    assert "| late-opening |" in text and "--oracle cameras" in text


def test_oracle_failures_truth_oracle_is_the_registered_oracle():
    """``--oracle truth`` is ``oracle`` on privileged state with its defaults; ``--oracle cameras`` is
    ``oracle-cameras``'s options on the cameras, and its truth-aimed twin keeps only the teacher's
    tolerances."""
    from agents.inference.scripted import CAMERAS_ORACLE_OPTIONS

    module = _benchmark("oracle_failures")
    assert module.ORACLES == {"truth": ("privileged", {}), "cameras": ("cameras", CAMERAS_ORACLE_OPTIONS)}
    assert module.TRUTH_AIMED_OPTIONS == {"hold_tolerance": CAMERAS_ORACLE_OPTIONS["hold_tolerance"],
                                          "cut_tolerance": CAMERAS_ORACLE_OPTIONS["cut_tolerance"]}
    assert set(module.VARIANTS) >= {"retry-after-backoffs", "ir-centred-rise"}


@pytest.mark.slow
def test_student_failures_plays_the_students_episodes_and_lets_the_teacher_take_over(tmp_path):
    """The camera student trained on the ideal camera model (``agents/policies/starts/``), its
    network alone (``--handover none``) on the ideal model, on two PickIsolated bench seeds:
    2,000,053, which it misses at the time limit with the teacher closing and the fingers held
    part-open, and 2,000,054, which it picks.  Handed over as its config says (the default), it
    picks both, in berry eval's episodes to the bit (``berry eval --json`` in a process of its own)."""
    student = "agents/policies/starts/student_dense_cameras_ideal.zip"
    ideal = ["--env-kwargs", '{"camera_model": "ideal"}']
    text, figures = _run("student_failures.py", "--policy", student, "--handover", "none", "--env",
                         "berry_env/PickIsolated-v0", "--episodes", "2", "--seed", "2000053", "--workers", "1", *ideal,
                         tmp_path=tmp_path)
    assert figures["teacher"] == "oracle" and figures["teacher_options"]["target_from"] == "cameras"
    (env_figures,) = figures["envs"]
    miss, pick = env_figures["records"]
    assert (miss["seed"], pick["seed"]) == (2_000_053, 2_000_054)
    assert env_figures["damage_free"] == 1 and pick["damage_free_success"] and pick["miss"] is None
    assert pick["teacher_takeover"] is None  # only a miss is handed over
    assert miss["miss"] == "time limit, closed" and miss["steps"] == 300
    # the teacher closed while the student acted; the student's opening command then stayed short
    # of the teacher's -1, and the servo never read closed (0.6 deg), so the teacher never cut
    assert miss["teacher_closing_steps"] > 100 and -0.9 < miss["closing_opening_mean"] < -0.3
    assert miss["servo_deg_at_end"] > 1.0
    assert miss["teacher_cut_labels"] >= 1  # the teacher's label was a cut at some step; the student did not cut
    assert miss["teacher_takeover"] is True  # from the student's state at step 100 the teacher picks
    row = next(r for r in env_figures["misses"] if r["miss"] == "time limit, closed")
    assert (row["episodes"], row["takeover_tried"], row["takeover_picked"]) == (1, 1, 1)
    # the same episodes as berry eval's (run in a process of its own, not in this one: once another
    # test has imported rl-zoo3, its patched TimeLimit adds an info key at the time limit, which the
    # episode hash sees)
    evaluated = tmp_path / "eval.json"
    proc = subprocess.run([sys.executable, "-m", "berry_cli", "eval", "--policy", student, "--env",
                           "berry_env/PickIsolated-v0", "--episodes", "2", "--seed", "2000053", "--workers", "1",
                           *ideal, "--json", str(evaluated)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    committed = {e["seed"]: e["episode_hash"] for e in json.loads(evaluated.read_text())["episodes_detail"]}
    assert "| time limit, closed | 1 | 1 |" in text
    _, handed = _run("student_failures.py", "--policy", student, "--env", "berry_env/PickIsolated-v0", "--episodes",
                     "2", "--seed", "2000053", "--workers", "1", *ideal, tmp_path=tmp_path)
    records = handed["envs"][0]["records"]
    assert handed["handover"] is None and [r["damage_free_success"] for r in records] == [True, True]
    assert all(isinstance(r["handover_step"], int) and 1 <= r["handover_step"] < r["steps"] for r in records)
    assert miss["handover_step"] is None and pick["handover_step"] is None  # the network alone never hands over
    assert [r["episode_hash"] for r in records] == [committed[2_000_053], committed[2_000_054]]
    assert miss["episode_hash"] != committed[2_000_053]


def test_oracle_failures_classify_puts_a_record_in_one_class():
    classify = _benchmark("oracle_failures").classify
    base = {"damage_free_success": False, "wrong": False, "damaged": False, "picked": 0}
    assert classify({**base, "damage_free_success": True}, [1, 0, 1]) is None
    assert classify({**base, "wrong": True, "damaged": True, "picked": 1}, [1, 0, 1]) == "took a neighbour"
    assert classify({**base, "damaged": True}, [1, 0, 0]) == "damaged the target"
    assert classify(base, [0, 0, 0]) == "time limit, never opened"
    assert classify(base, [1, 1, 0]) == "time limit, backing off"
    assert classify(base, [1, 0, 0]) == "time limit, open below the cut"
    assert classify(base, [1, 0, 1]) == "time limit, closed"
    assert classify({**base, "picked": 1}, [1, 0, 1]) == "other"


def test_reset_parts_times_every_stage_of_a_reset(tmp_path):
    text, figures = _run("reset_parts.py", "--env", "berry_env/PickIsolated-v0", "berry_env/Harvest-v0",
                         "--resets", "3", "--rounds", "1", tmp_path=tmp_path)
    assert [r["env_id"] for r in figures["rows"]] == ["berry_env/PickIsolated-v0", "berry_env/Harvest-v0"]
    for r in figures["rows"]:
        parts = r["parts_ms"]
        assert len(r["reset_ms_rounds"]) == 1 and r["reset_ms"] > 0
        # every stage ran (leaves aside: PickIsolated has none), and none is counted twice: the stages
        # are disjoint stretches of the reset, so with one round they add up to less than it
        assert all(parts[p] > 0 for p in parts if p not in ("Bullet: leaves placed", "the rest"))
        assert parts["the rest"] > 0
    assert "| **reset** |" in text and "| of which Bullet's stages |" in text


SCRIPTS = sorted(p.stem for p in (ROOT / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_benchmark_imports_and_answers_help(script, monkeypatch, capsys):
    """The smallest case of each benchmark script: imported as its command line imports it (its
    folder on the path) and asked for ``--help``."""
    import importlib

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    monkeypatch.setattr(sys, "argv", [f"{script}.py", "--help"])
    module = importlib.import_module(script)
    with pytest.raises(SystemExit) as done:
        module.main()
    assert done.value.code == 0 and "usage:" in capsys.readouterr().out


def test_stem_plan_sources_agree_with_eq_13_and_the_shape_model():
    """The paper's plan is Eq. 13's move; the section's other side differs only on the cap; the
    bottom view's calyx is its shoulder plus the shape model's shoulder depth."""
    from berry_env.berry.shape import BerryShape
    from berry_env.gripper.geometry import DEFAULT_GEOMETRY
    from berry_env.perception.stem_length import stem_offset_z

    sps = _benchmark("stem_plan_sources")
    shape = BerryShape(0.030)
    on_cap = 0.5 * (shape.cal_diameter + shape.shoulder_diameter)  # a section between D_cal and D_max
    l_sg = 0.015
    h = sps.calyx_heights(on_cap, l_sg, 0.030, view_shoulder=l_sg - 0.002, widest=None)
    assert stem_offset_z(0.010, on_cap, l_sg, 0.030) == pytest.approx(0.010 + h["ir_below_shoulder"]
                                                                     - DEFAULT_GEOMETRY.cut_height, abs=1e-12)
    # the camera puts the shoulder 2 mm below the section: the section is on the cap's upper side
    upper = l_sg + 2.0 * shape.shoulder_depth - shape.depth_of_section(on_cap)
    assert h["ir_nearer_bottom_view"] == pytest.approx(upper) and upper < h["ir_below_shoulder"]
    assert h["bottom_view"] == pytest.approx(l_sg - 0.002 + shape.shoulder_depth)
    assert h["mean_of_both"] == pytest.approx(0.5 * (h["bottom_view"] + h["ir_below_shoulder"]))
    assert h["ir_widest_section_d_max"] == h["ir_below_shoulder"]  # no widest section: the paper's D_max
    on_cone = 0.9 * shape.cal_diameter  # below D_cal a section has one side only
    cone = sps.calyx_heights(on_cone, l_sg, 0.030, view_shoulder=l_sg + 0.010, widest=0.028)
    assert cone["ir_nearer_bottom_view"] == cone["ir_below_shoulder"]
    assert cone["ir_widest_section_d_max"] == pytest.approx(l_sg + BerryShape(0.028).depth_of_section(on_cone))
    without_view = sps.calyx_heights(on_cap, l_sg, 0.030, view_shoulder=None, widest=None)
    assert without_view["bottom_view"] == without_view["ir_nearer_bottom_view"] == without_view["ir_below_shoulder"]


@pytest.mark.slow
def test_stem_plan_sources_records_the_episodes_berry_eval_runs(tmp_path):
    """On four PickDense bench seeds (the student of ``agents/policies/starts/`` trained for the
    realistic model picks 2,000,001 by its own cut and 2,000,003 through the paper's stem move), the
    paper's plan leaves the stems ``berry eval`` records, and the counts of shippable stems are of the
    damage-free picks."""
    from agents.evaluation import evaluate

    student = "agents/policies/starts/student_dense_cameras_realistic_suite.zip"
    text, figures = _run("stem_plan_sources.py", "--policy", student, "--episodes", "4", "--seed", "2000000",
                         "--workers", "1", tmp_path=tmp_path)
    assert figures["policy"] == student
    env = figures["envs"]["berry_env/PickDense-v0"]
    records = env["records"]
    assert records and env["damage_free_picks"] == sum(r["damage_free"] for r in records)
    evaluated = {e["seed"]: e for e in evaluate(figures["policy"], "berry_env/PickDense-v0", 4, seed=2_000_000,
                                                 env_kwargs={"obs_mode": "cameras"})["episodes_detail"]}
    assert {r["seed"]: r["stem_move"] for r in records if r["damage_free"]} == {2_000_001: False, 2_000_003: True}
    for r in records:
        assert r["stem_length_mm"] == evaluated[r["seed"]]["stem_length_mm"]
        assert r["stems_mm"]["ir_below_shoulder"] == pytest.approx(r["stem_length_mm"])
        if r["stem_move"]:
            assert abs(r["moved_mm"] - r["planned_move_mm"]) < 2.0  # the move went about where it was planned
        else:
            assert set(r["stems_mm"].values()) == {r["stem_length_mm"]}
    assert env["shippable"]["ir_below_shoulder"] == sum(r["damage_free"] and r["stem_in_spec"] for r in records)
    assert "| PickDense-v0 |" in text and "exact_plan" in text


@pytest.mark.slow
def test_stem_spread_groups_the_controllers_stems(tmp_path):
    # on the ideal camera model, whose episodes the script's recorded figures are of
    text, figures = _run("stem_spread.py", "--episodes", "4", "--workers", "1", "--env-kwargs",
                         '{"camera_model": "ideal"}', tmp_path=tmp_path)
    for env_id in ("berry_env/PickIsolated-v0", "berry_env/PickDense-v0"):
        env = figures["envs"][env_id]
        records = env["records"]
        assert env["groups"]["all cut"]["episodes"] == len(records) >= 1
        assert all(r["stem_in_spec"] == (5.0 <= r["stem_length_mm"] <= 15.0) for r in records)
        assert set(env["correlations"]) == {"d_max_error_mm", "tilt_deg"}
    assert "| PickDense-v0 | none of these |" in text and "correlation with the D_max error" in text


@pytest.mark.slow
def test_camera_ablation_runs_every_part_off_and_pairs_it_with_the_realistic_model(tmp_path):
    ABLATIONS = _benchmark("camera_ablation").ABLATIONS
    from agents.evaluation import evaluate

    text, figures = _run("camera_ablation.py", "--policy", "baseline-cameras", "--env", "berry_env/PickCluster-v0",
                         "--episodes", "2", "--workers", "2", tmp_path=tmp_path)
    rows = figures["rows"]
    assert [r["ablation"] for r in rows] == list(ABLATIONS)
    assert rows[0]["vs_realistic"] is None
    assert all(set(r["vs_realistic"]) == {"key", "only_policy", "only_reference", "p_value"} for r in rows[1:])
    ideal = evaluate("baseline-cameras", "berry_env/PickCluster-v0", 2, 3_000_000, env_kwargs={"camera_model": "ideal"})
    assert rows[-1]["ablation"] == "ideal model"
    assert rows[-1]["damage_free_success_rate"] == ideal["damage_free_success_rate"]
    assert "| baseline-cameras | ideal model |" in text


@pytest.mark.slow
def test_track_loss_counts_the_streams_reports_for_each_setting(tmp_path):
    from agents.evaluation import evaluate

    text, figures = _run("track_loss.py", "--episodes", "2", tmp_path=tmp_path)
    rows = figures["rows"]
    assert [r["setting"] for r in rows] == ["realistic (default)", "every part above off",
                                             "every part above off, gate 200 mm"]
    for r in rows:
        for key in ("platform_no_report_share", "platform_outside_gate_share", "container_no_report_share",
                    "container_outside_gate_share", "platform_stale_episode_share", "container_stale_episode_share"):
            assert 0.0 <= r[key] <= 1.0, (key, r[key])
    assert rows[2]["platform_outside_gate_share"] == rows[2]["container_outside_gate_share"] == 0.0
    # the same episodes as the evaluator's
    assert rows[0]["damage_free_success_rate"] == evaluate("oracle-cameras", "berry_env/PickDense-v0", 2,
                                                           3_000_000)["damage_free_success_rate"]
    assert "| realistic (default) |" in text


@pytest.mark.slow
def test_track_loss_tracker_rows_pair_each_tracker_with_the_default(tmp_path):
    TRACKER_SETTINGS = _benchmark("track_loss").TRACKER_SETTINGS

    text, figures = _run("track_loss.py", "--tracker", "--episodes", "2", tmp_path=tmp_path)
    rows = figures["rows"]
    assert [r["setting"] for r in rows] == list(TRACKER_SETTINGS)
    assert rows[0]["env_kwargs"] == {} and rows[0]["vs_first_row"] is None
    assert all(set(r["vs_first_row"]) == {"key", "only_policy", "only_reference", "p_value"} for r in rows[1:])
    assert all(len(r["episodes_detail"]) == 2 for r in rows)
    assert "| coasting gate, 100 mm/s to 35 mm |" in text


@pytest.mark.slow
def test_offline_baselines_pairs_every_row_with_the_controller_and_the_student(tmp_path):
    # the rows that need no extra (the IQL row needs d3rlpy, the offline extra)
    text, figures = _run("offline_baselines.py", "--episodes", "2", "--workers", "1", "--rows", "baseline",
                         "student", "bc", "--out", str(tmp_path), tmp_path=tmp_path)
    rows = {row["row"]: row for row in figures["rows"]}
    assert list(rows) == ["baseline", "student", "bc"]
    assert rows["bc"]["policy"] == "results/offline/bc_dense_cameras_from_dataset/model.zip"
    assert [e["seed"] for e in rows["bc"]["episodes_detail"]] == [2_000_000, 2_000_001]
    assert set(rows["bc"]["paired"]) == {"baseline", "student"} and set(rows["baseline"]["paired"]) == {"student"}
    for pair in rows["bc"]["paired"].values():
        assert {"damage_free", "shippable"} == set(pair) and 0 <= pair["damage_free"]["p_value"] <= 1
    assert "| bc |" in text and (tmp_path / "offline.md").read_text(encoding="utf-8") in text
