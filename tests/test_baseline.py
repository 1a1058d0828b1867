"""The paper's controller: its parts, its state machine, and a seeded pick."""

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401
from baselines import PID, ControllerConfig, PaperController, Phase
from berry_env.observation import DEFAULT_OBS_SIZE, DIAMETER_SCALE, DISPLACEMENT_SCALE
from berry_env.gripper import DEFAULT_GEOMETRY as G
from berry_env.gripper import servo_angle_for_opening
from berry_env.units import mm


def test_pid_proportional_step_and_limit():
    pid = PID(kp=2.0, ki=0.0, kd=0.0, dt=0.05, limit=0.1)
    assert pid(0.01) == pytest.approx(0.02)
    assert pid(1.0) == pytest.approx(0.1)  # saturated at the mount's speed
    assert pid(-1.0) == pytest.approx(-0.1)


def test_pid_integral_and_anti_windup():
    pid = PID(kp=0.0, ki=10.0, kd=0.0, dt=0.1, limit=1.0)
    outs = [pid(0.5) for _ in range(4)]
    assert outs == pytest.approx([0.5, 1.0, 1.0, 1.0])
    assert pid.integral == pytest.approx(0.1)  # stopped integrating once saturated
    pid.reset()
    assert pid(0.0) == 0.0


def test_pid_derivative():
    pid = PID(kp=0.0, ki=0.0, kd=1.0, dt=0.5, limit=10.0)
    assert pid(0.0) == 0.0
    assert pid(1.0) == pytest.approx(2.0)


def test_pid_closed_loop_settles_like_the_paper():
    """First-order plant (the mount follows the velocity) from the paper's 6.34 mm error."""
    cfg = ControllerConfig.load()
    pid = PID(cfg.kp_per_s, cfg.ki_per_s2, cfg.kd, 0.05, 0.1)
    e, t, t15 = mm(6.34), 0.0, None
    while e > mm(0.1) and t < 10:
        e -= pid(e) * 0.05
        t += 0.05
        if t15 is None and e < mm(1.5):
            t15 = t
    assert 0.5 < t15 < 1.5 and 2.0 < t < 4.0


def test_config_rejects_unknown_and_bad_settings(tmp_path):
    with pytest.raises(ValueError, match=r"unknown controller setting\(s\) \['kp'\]"):
        ControllerConfig.load(kp=1.0)
    with pytest.raises(ValueError, match="threshold_mm"):
        ControllerConfig.load(threshold_mm=float("nan"))


def _obs(disp=(0.0, 0.0, -0.08), diameter=0.03, servo=0.0, ir=(0.0, 0.0, 0.0)):
    o = np.zeros(DEFAULT_OBS_SIZE, dtype=np.float32)
    o[0:3] = ir
    o[3] = servo / G.max_servo_angle
    o[4:7] = np.asarray(disp) / DISPLACEMENT_SCALE
    o[7] = diameter / DIAMETER_SCALE
    return o


def test_state_machine_transitions():
    ctl = PaperController()
    target = float(servo_angle_for_opening(0.015 + mm(6)))
    # not centred, fingers closed: stays in APPROACH, opens the fingers, moves under the detection
    a, _ = ctl.predict(_obs(disp=(0.004, 0.0, -0.08)))
    assert ctl.phase() == Phase.APPROACH and a[0] < 0 and a[3] > -1 and a[4] < 0
    # centred and open: SEARCH, lifting slowly
    ctl.predict(_obs(servo=target))
    assert ctl.phase() == Phase.SEARCH
    a, _ = ctl.predict(_obs(servo=target))
    assert a[2] == pytest.approx(ControllerConfig.load().search_speed_m_s / 0.1, rel=1e-5)
    # lifted past the berry with nothing seen: give up and cut
    a, _ = ctl.predict(_obs(servo=target, disp=(0.0, 0.0, -0.005)))
    assert ctl.phase() == Phase.CUT and a[4] > 0.5


def test_search_to_align_to_stem_to_cut_on_synthetic_readings():
    ctl = PaperController()
    ctl._states.clear()
    ctl.reset(0)
    st = ctl._states[0]
    st.phase = Phase.SEARCH
    target = float(servo_angle_for_opening(0.015 + mm(6)))
    # a centred 29 mm section of a 30 mm berry seen by all three sensors at equal distance
    from berry_env.gripper import finger_angle
    from berry_env.perception import reflected_signal

    theta = float(finger_angle(target))
    ring = G.joint_circle_radius - G.ir_mount_distance * np.cos(theta)
    mdp = (ring - 0.0145) / np.sin(theta)
    counts = float(reflected_signal(mdp)) / 1023.0
    ctl.predict(_obs(servo=target, ir=(counts, counts, counts)))
    assert ctl.phase() == Phase.ALIGN
    ctl.predict(_obs(servo=target, ir=(counts, counts, counts)))
    assert ctl.phase() == Phase.STEM  # centred: under the 1.5 mm threshold at once
    assert st.target_z > -0.08  # offset_z moves the gripper up
    a, _ = ctl.predict(_obs(servo=target, disp=(0, 0, st.target_z)))
    assert ctl.phase() == Phase.CUT and a[4] > 0.5


def test_batch_predict_and_episode_start():
    ctl = PaperController()
    batch = np.stack([_obs(disp=(0.01, 0, -0.08)), _obs()])
    actions, _ = ctl.predict(batch, episode_start=np.array([True, True]))
    assert actions.shape == (2, 5) and actions.dtype == np.float32
    assert ctl.phase(0) == Phase.APPROACH


def test_seeded_run_on_isolated_berries_picks():
    env = gym.make("berry_env/PickIsolated-v0")
    ctl = PaperController()
    try:
        wins, stems = 0, []
        for seed in range(5):
            obs, _ = env.reset(seed=100 + seed)
            ctl.reset(0)
            for _ in range(300):
                action, _ = ctl.predict(obs)
                obs, _, term, trunc, info = env.step(action)
                if term or trunc:
                    break
            wins += info["is_success"]
            if info["target_cut"]:
                stems.append(info["stem_length_mm"])
        assert wins >= 4
        assert abs(np.mean(stems) - 10.0) < 3.0
    finally:
        env.close()


@pytest.mark.slow
def test_harvest_controller_runs_a_row_end_to_end():
    """Three rows (seeds 0-2, 3-4 clusters each), under the ideal camera model: the controller
    picks every ripe berry but at most one over the three, and every picked berry ends in the
    punnet."""
    from baselines.harvest_controller import HarvestController

    env = gym.make("berry_env/Harvest-v0", camera_model="ideal")
    picked = targets = in_punnet = 0
    try:
        for seed in range(3):
            obs, info = env.reset(seed=seed)
            w = env.unwrapped.world
            ctl = HarvestController(ir_spec=env.unwrapped.ir_spec, calibration=env.unwrapped.ir_sensors.calibration,
                                    capacity=w.scene.container_capacity)
            while True:
                action, _ = ctl.predict(obs)
                obs, _, term, trunc, info = env.step(action)
                if term or trunc:
                    break
            assert term and not trunc
            assert info["targets"] >= 3
            assert 3.0 < info["picking_time_s"] / info["berries_picked"] < 15.0
            picked += info["berries_picked"]
            targets += info["targets"]
            in_punnet += info["in_punnet"]
        assert picked >= targets - 1
        assert in_punnet == picked
    finally:
        env.close()


@pytest.mark.slow
def test_eval_with_two_workers_equals_one():
    from agents.evaluation import evaluate

    one = evaluate("baseline", "berry_env/PickCluster-v0", 4, seed=7, workers=1)
    two = evaluate("baseline", "berry_env/PickCluster-v0", 4, seed=7, workers=2)
    assert one == two
    for key in ("env_id", "policy", "episodes", "seed", "success_rate", "success_ci95", "damage_free_success_rate",
                "damage_rate", "wrong_berry_rate", "stem_length_mm", "time_per_berry_s"):
        assert key in one
    lo, hi = one["success_ci95"]
    assert 0.0 <= lo <= one["success_rate"] <= hi <= 1.0


def test_wilson_interval():
    from agents.evaluation.stats import wilson_interval

    lo, hi = wilson_interval(27, 30)
    assert lo == pytest.approx(0.7438, abs=1e-3) and hi == pytest.approx(0.9654, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_berry_eval_cli_writes_json(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "eval.json"
    subprocess.run([sys.executable, "-m", "berry_cli", "eval", "--policy", "random", "--env",
                    "berry_env/PickIsolated-v0", "--episodes", "3", "--seed", "5", "--json", str(out)],
                   check=True, capture_output=True)
    data = json.loads(out.read_text())
    assert data["episodes"] == 3 and data["seed"] == 5 and data["policy"] == "random"


@pytest.mark.slow
def test_berry_eval_cli_pairs_two_runs(tmp_path):
    """``--paired-with`` another run's JSON prints and writes the exact paired comparison of the two
    runs on the same seeds (the controller against random actions on PickIsolated: it picks every
    episode random actions miss); a file of another env is refused before any episode runs."""
    import json
    import subprocess
    import sys

    from agents.evaluation import paired_comparison

    def run(policy, out, *extra):
        return subprocess.run([sys.executable, "-m", "berry_cli", "eval", "--policy", policy, "--env",
                               "berry_env/PickIsolated-v0", "--episodes", "3", "--seed", "5", "--json", str(out),
                               *extra], capture_output=True, text=True)

    random_run, baseline_run = tmp_path / "random.json", tmp_path / "baseline.json"
    assert run("random", random_run).returncode == 0
    done = run("baseline", baseline_run, "--paired-with", str(random_run))
    assert done.returncode == 0, done.stderr
    a, b = json.loads(baseline_run.read_text()), json.loads(random_run.read_text())
    expected = paired_comparison(a["episodes_detail"], b["episodes_detail"])
    shippable = paired_comparison(a["episodes_detail"], b["episodes_detail"], "shippable_success")
    assert a["paired_with"] == {"file": str(random_run), "policy": "random", **expected, "shippable": shippable}
    assert shippable["key"] == "shippable_success" and "shippable, paired with random" in done.stdout
    assert expected["only_policy"] >= 1  # the controller picks isolated berries, random actions do not
    assert f"+{expected['only_policy']} / -{expected['only_reference']}" in done.stdout
    b["env_id"] = "berry_env/PickDense-v0"
    (tmp_path / "dense.json").write_text(json.dumps(b))
    refused = run("baseline", tmp_path / "x.json", "--paired-with", str(tmp_path / "dense.json"))
    assert refused.returncode != 0 and "must be a berry eval --json file of berry_env/PickIsolated-v0" in refused.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.slow
def test_berry_paper_reduced_produces_every_key(tmp_path):
    from berry_cli.paper import run

    res = run(tmp_path, episodes=2, seed=0, workers=1)
    for key in ("fig4", "fig5", "diameter_error_mm", "pid_settle_s", "stem_length_mm", "isolated_success_by_offset",
                "field_success", "time_per_berry_s"):
        assert key in res, key
    assert set(res["pid_settle_s"]) == {"1.5mm", "0.1mm"}
    assert set(res["field_success"]) >= {"with_damage", "without_damage"}
    assert set(res["time_per_berry_s"]) >= {"picking", "total"}
    assert {"mean", "std"} <= set(res["diameter_error_mm"]) and {"mean", "std"} <= set(res["stem_length_mm"])
    for name in ("report.md", "paper.json", "fig4_kinematics.png", "fig5_ir.png", "fig7_fig9.png"):
        assert (tmp_path / name).is_file()


def test_the_camera_aimed_oracle_backs_off_while_both_streams_are_lost():
    """``back_off_when_lost``: while both detection streams have reported nothing for that long,
    the oracle aimed by the cameras goes down and does not cut; without it, it keeps aiming.  It
    needs ``target_from="cameras"`` and a number of seconds >= 0, each refused by name otherwise."""
    from baselines.oracle import OraclePolicy

    commands = {}
    for back_off in (0.5, 0.0):
        # no track reset and no false detections (one may lie in the gate): nothing is reported
        env = gym.make("berry_env/PickDense-v0", obs_mode="cameras", camera_track_reset_s=0.0,
                       camera_false_positive_rate=0.0)
        u = env.unwrapped
        oracle = OraclePolicy(env, target_from="cameras", back_off_when_lost=back_off)
        obs, _ = env.reset(seed=5)
        for stream in (u.camera_stream, u.container_stream):  # both tracks 100 mm off: lost from here on
            stream._track = stream._track + np.array([0.1, 0.0, 0.0])
        actions = []
        for _ in range(30):
            action, _ = oracle.predict(obs)
            actions.append(action)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        commands[back_off] = np.array(actions)
        env.close()
    late = commands[0.5][15:]  # from 0.75 s: both reports older than 0.5 s
    assert np.all(late[:, 2] < 0) and np.all(late[:, :2] == 0) and np.all(late[:, 4] < 0)
    assert not np.all(commands[0.0][15:, 2] < 0)
    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras")
    with pytest.raises(ValueError, match="back_off_when_lost"):
        OraclePolicy(env, target_from="cameras", back_off_when_lost=-1.0)
    with pytest.raises(ValueError, match="back_off_when_lost"):
        OraclePolicy(env, back_off_when_lost=0.5)
    env.close()


def test_the_controller_on_both_cameras_backs_off_while_both_streams_are_lost():
    """``back_off_when_lost_s``: while it approaches or searches and both cameras' reports are
    older than that, the controller descends at the oracle's back-off speed, without moving
    sideways or cutting; a fresh report from either camera, an alignment under way, or the
    setting at 0 (the default) leaves it as it was.  It needs both cameras; a bad value is refused
    by name."""
    from baselines.oracle import BACKOFF_SPEED
    from berry_env.observation import CAMERA, CONTAINER_CAMERA

    def cameras_obs(camera_age: float, container_age: float) -> np.ndarray:
        o = np.zeros(CONTAINER_CAMERA.stop, dtype=np.float32)
        o[:DEFAULT_OBS_SIZE] = _obs(disp=(0.004, 0.0, -0.08))
        o[CAMERA["camera_displacement"]] = np.array([0.004, 0.0, -0.08]) / DISPLACEMENT_SCALE
        o[CAMERA["camera_hidden"]] = 0.2
        o[CAMERA["camera_age"]] = camera_age
        o[CONTAINER_CAMERA["container_age"]] = container_age
        o[CONTAINER_CAMERA["container_hidden"]] = 1.0
        return o

    def first_action(back_off: float, obs: np.ndarray, phase: Phase = Phase.APPROACH) -> np.ndarray:
        ctl = PaperController(ControllerConfig.load(back_off_when_lost_s=back_off), camera_stream=True,
                              bottom_view=True)
        ctl.reset(0)
        ctl._states[0].phase = phase
        return ctl.predict(obs)[0]

    lost = cameras_obs(0.6, 0.6)
    for phase in (Phase.APPROACH, Phase.SEARCH):
        action = first_action(0.5, lost, phase)
        assert action[2] == pytest.approx(-BACKOFF_SPEED) and np.all(action[:2] == 0) and action[4] < 0
    assert first_action(0.0, lost)[0] < 0  # off: it moves under the detection as before
    assert first_action(0.5, cameras_obs(0.1, 0.6))[0] < 0  # the platform camera sees it
    assert first_action(0.5, cameras_obs(0.6, 0.1))[2] >= 0  # the container camera sees it
    assert first_action(0.5, lost, Phase.ALIGN)[2] == 0  # aligning on the IR sensors: no back-off
    with pytest.raises(ValueError, match="back_off_when_lost_s needs both cameras"):
        PaperController(ControllerConfig.load(back_off_when_lost_s=0.5), camera_stream=True)
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match=f"back_off_when_lost_s must be >= 0 s .* got {bad}"):
            ControllerConfig.load(back_off_when_lost_s=bad)
