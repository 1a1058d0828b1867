"""The realistic camera model (``berry_env.perception.camera_model``): its error persists through
an episode, a neighbour is reported in the target's place where one is near and never in
PickIsolated, the detector's score falls with the target's visibility, the arm's offset enters
the platform camera's displacement and not the container camera's, and the ideal model keeps the
episodes it gave before the realistic one existed."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401
from berry_env.observation import decode_camera
from berry_env.perception.camera_model import CameraErrors, CameraModelSpec

ROOT = Path(__file__).resolve().parents[1]
STILL = np.array([0.0, 0.0, 0.0, -1.0, -1.0], dtype=np.float32)
RISE_OPEN = np.array([0.0, 0.0, 0.4, 0.6, -1.0], dtype=np.float32)


def _errors_over_episode(model: str, seed: int, steps: int = 60) -> np.ndarray:
    """[m] the platform stream's reported centre minus the target's true centre at each new image
    of a still gripper's PickIsolated episode (the target in full view)."""
    env = gym.make("berry_env/PickIsolated-v0", obs_mode="camera", camera_model=model, camera_latency_s=0.0,
                   camera_miss_rate=0.0, camera_false_positive_rate=0.0)
    env.reset(seed=seed)
    u = env.unwrapped
    out = []
    for _ in range(steps):
        env.step(STILL)
        out.append(u.camera_stream.latest.shoulder_centre - u.world.fruit_shoulder_centre(0))
    env.close()
    return np.array(out)


@pytest.mark.slow
def test_the_realistic_error_persists_through_an_episode_and_the_ideal_one_renews():
    # the error early and late in an episode (2.5 s apart: e^(-2.5 / 0.3) of the renewing part
    # is left) over 24 episodes: correlated under the realistic model (the hand-eye offset,
    # 2 mm per axis, beside a 2 mm renewing error: 0.5 expected), not under the ideal one
    corr = {}
    for model in ("realistic", "ideal"):
        early, late = [], []
        for seed in range(24):
            e = _errors_over_episode(model, seed)
            early.append(e[8])
            late.append(e[58])
        corr[model] = np.corrcoef(np.ravel(early), np.ravel(late))[0, 1]
    assert corr["realistic"] > 0.3, corr
    assert abs(corr["ideal"]) < 0.25, corr


def test_the_episode_offsets_hold_still_and_are_drawn_anew_each_episode():
    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras")
    env.reset(seed=3)
    u = env.unwrapped
    first = u.camera_errors.camera_offsets.copy(), u.arm_offset.copy()
    for _ in range(30):
        env.step(RISE_OPEN)
    assert np.array_equal(u.camera_errors.camera_offsets, first[0]) and np.array_equal(u.arm_offset, first[1])
    env.reset(seed=4)
    assert not np.array_equal(u.camera_errors.camera_offsets, first[0])
    env.reset(seed=3)  # the same seed, the same draws
    assert np.array_equal(u.camera_errors.camera_offsets, first[0]) and np.array_equal(u.arm_offset, first[1])
    env.close()


def _stream_totals(env_id: str, episodes: int, counters: tuple[str, ...], steps: int = 40, **kwargs) -> dict:
    """Both streams' ``counters`` (and ``images``), summed over ``episodes`` episodes of the gripper
    rising with its fingers open into the target's cluster."""
    env = gym.make(env_id, obs_mode="cameras", **kwargs)
    u = env.unwrapped
    totals = dict.fromkeys((*counters, "images"), 0)
    for seed in range(episodes):
        env.reset(seed=seed)
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(RISE_OPEN)
            if term or trunc:
                break
        for name in totals:
            totals[name] += getattr(u.camera_stream, name) + getattr(u.container_stream, name)
    env.close()
    return totals


def _swaps(env_id: str, episodes: int, steps: int = 40, **kwargs) -> tuple[int, int]:
    """(neighbour swaps, images) of both streams (``_stream_totals``)."""
    t = _stream_totals(env_id, episodes, ("swaps",), steps, **kwargs)
    return t["swaps"], t["images"]


FIXED_GATE = {"camera_gate_growth_mm_s": 0.0}
"""The tracker's gate held at ``camera_gate_mm`` (no coasting growth)."""


@pytest.mark.slow
def test_identity_swaps_happen_where_neighbours_are_near_and_never_in_pick_isolated():
    isolated, _ = _swaps("berry_env/PickIsolated-v0", 12)
    assert isolated == 0
    # with the gate fixed, a neighbour takes the track where it overlaps the target
    near, near_images = _swaps("berry_env/PickDense-v0", 12, neighbour_distance_mm=[16, 26], **FIXED_GATE)
    far, far_images = _swaps("berry_env/PickDense-v0", 12, neighbour_distance_mm=[40, 50], **FIXED_GATE)
    assert near > 0
    assert near / near_images > 2 * far / far_images, (near, near_images, far, far_images)


def test_the_coasting_gate_widens_without_a_report_up_to_its_cap():
    spec = CameraModelSpec(gate=0.02, gate_growth=0.1, gate_max=0.035)
    assert spec.coasting_gate(0.0) == 0.02
    assert spec.coasting_gate(0.1) == pytest.approx(0.03)
    assert spec.coasting_gate(5.0) == 0.035
    assert CameraModelSpec(gate=0.05, gate_growth=0.1, gate_max=0.035).coasting_gate(1.0) == 0.05  # never below the gate
    assert CameraModelSpec(gate_growth=0.0).coasting_gate(9.0) == 0.02
    for bad in ({"gate_growth": -1.0}, {"gate_max": float("nan")}, {"track_gain": 0.0}, {"track_gain": 1.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            CameraModelSpec(**bad)


@pytest.mark.slow
def test_a_widening_gate_lets_a_coasting_track_take_neighbours_farther_off():
    """Neighbours 40-50 mm off rarely take a fixed gate's track; a gate that widens while no
    detection is reported (up to 50 mm) reaches them, and with it fewer images go unreported."""
    counters = ("swaps", "dropped")
    scene = {"neighbour_distance_mm": [40, 50]}
    fixed = _stream_totals("berry_env/PickDense-v0", 12, counters, **scene, **FIXED_GATE)
    widening = _stream_totals("berry_env/PickDense-v0", 12, counters, **scene, camera_gate_growth_mm_s=100.0,
                              camera_gate_max_mm=50.0)
    assert widening["swaps"] > 3 * max(fixed["swaps"], 1), (fixed, widening)
    assert widening["dropped"] < fixed["dropped"], (fixed, widening)


def test_no_swaps_under_the_ideal_model():
    swaps, images = _swaps("berry_env/PickDense-v0", 4, neighbour_distance_mm=[16, 26], camera_model="ideal")
    assert swaps == 0 and images > 0


@pytest.mark.slow
def test_no_swaps_with_the_neighbours_left_out_of_the_candidates():
    """``camera_neighbour_candidates=False`` (the ablation switch): the scenes where swaps happen
    (``test_identity_swaps_happen_where_neighbours_are_near_and_never_in_pick_isolated``) give none,
    and the streams still report (misses and false detections stay)."""
    t = _stream_totals("berry_env/PickDense-v0", 12, ("swaps", "false_reports"), neighbour_distance_mm=[16, 26],
                       camera_neighbour_candidates=False)
    swaps, images, false_reports = t["swaps"], t["images"], t["false_reports"]
    assert swaps == 0 and images > 0 and false_reports > 0
    with pytest.raises(ValueError, match="camera_neighbour_candidates"):
        gym.make("berry_env/PickDense-v0", camera_neighbour_candidates="no")


def test_the_score_falls_with_visibility():
    spec = CameraModelSpec()
    errors = CameraErrors.draw(spec, 1, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    means = [np.mean([errors.score(h, rng) for _ in range(2000)]) for h in np.linspace(0.0, 0.8, 9)]
    assert all(a > b for a, b in zip(means, means[1:])), means
    assert all(0.0 <= errors.score(h, rng) <= 1.0 for h in (0.0, 0.5, 1.0) for _ in range(100))


def test_the_reported_hidden_fraction_is_a_noisy_score_linked_to_the_true_one():
    env = gym.make("berry_env/PickDense-v0", obs_mode="camera", camera_latency_s=0.0, camera_false_positive_rate=0.0)
    u = env.unwrapped
    reported, true = [], []
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        for _ in range(60):
            obs, _, term, trunc, _ = env.step(RISE_OPEN)
            cam = decode_camera(obs)
            if cam["age"] == 0.0 and u.camera_stream.latest.identity == 0:  # a detection of the target, this image
                reported.append(cam["hidden"])
                true.append(u.camera_stream.last_hidden)
            if term or trunc:
                break
    reported, true = np.array(reported), np.array(true)
    assert len(reported) > 50
    assert not np.allclose(reported, true, atol=1e-3)  # not the exact count
    assert np.corrcoef(reported, true)[0, 1] > 0.7
    env.close()


def test_the_arm_offset_enters_the_platform_displacement_and_not_the_container_cameras():
    kwargs = dict(obs_mode="cameras", camera_latency_s=0.0, camera_hand_eye_sigma_mm=0.0,
                  container_camera_offset_sigma_mm=0.0, detection_sigma_mm=0.0, detection_occlusion_sigma_mm=0.0,
                  camera_miss_rate=0.0, camera_false_positive_rate=0.0, arm_sigma_mm=5.0)
    env = gym.make("berry_env/PickIsolated-v0", **kwargs)
    obs, _ = env.reset(seed=2)
    u = env.unwrapped
    arm = u.arm_offset
    assert np.linalg.norm(arm) > 1e-3
    for _ in range(40):
        obs, *_ = env.step(RISE_OPEN)
        if u.container_stream.latest is not None and decode_camera(obs)["age"] == 0.0:
            break
    assert u.container_stream.latest is not None
    true = u.world.mount_position() - u.world.fruit_shoulder_centre(0)
    platform = u.reported_mount_position() - u.camera_stream.latest.shoulder_centre
    container = u.reported_mount_position() - u.container_stream.latest.shoulder_centre
    np.testing.assert_allclose(platform, true + arm, atol=2e-4)  # the berry swings a little
    np.testing.assert_allclose(container, true, atol=2e-4)
    env.close()


def test_the_camera_model_is_a_validated_kwarg_and_a_reset_option():
    with pytest.raises(ValueError, match="camera_model"):
        gym.make("berry_env/PickDense-v0", camera_model="perfect")
    with pytest.raises(ValueError, match="camera_miss_rate"):
        gym.make("berry_env/PickDense-v0", camera_miss_rate=1.5)
    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras")
    env.reset(seed=0, options={"camera_model": "ideal"})
    assert env.unwrapped.camera_errors is None
    env.reset(seed=0)
    assert env.unwrapped.camera_errors is not None
    with pytest.raises(ValueError, match="camera_gate_mm"):
        env.reset(seed=0, options={"camera_gate_mm": -1})
    env.close()


def test_the_ideal_model_keeps_its_episodes():
    # the golden file's ideal cases hash as the same episodes did before the realistic model
    # existed (tests/data/episode_hashes_ideal.json, written then); test_cpu_independence checks
    # that this machine reproduces the golden file
    golden = json.loads((ROOT / "tests" / "data" / "episode_hashes.json").read_text())["cases"]
    before = json.loads((ROOT / "tests" / "data" / "episode_hashes_ideal.json").read_text())["cases"]
    ideal = {name: case for name, case in golden.items() if "camera_model=ideal" in name}
    assert len(ideal) >= 5
    for name, case in ideal.items():
        old = name.replace(" camera_model=ideal", "")
        assert before[old]["hash"] == case["hash"], name


def test_the_streams_count_the_targets_detections_outside_the_gate():
    """``target_outside_gate`` (simulator truth for diagnosis): none under the ideal model, some with
    a 1 mm gate, which the target's own error leaves most of the time, and fewer with the default."""
    counts = {}
    for name, kwargs in (("ideal", {"camera_model": "ideal"}), ("tight", {"camera_gate_mm": 1.0, **FIXED_GATE}),
                         ("default", {})):
        t = _stream_totals("berry_env/PickDense-v0", 3, ("target_outside_gate",), 30, **kwargs)
        assert t["images"] > 0
        counts[name] = t["target_outside_gate"]
    assert counts["ideal"] == 0
    assert counts["tight"] > counts["default"], counts



def _reports_with_the_target_in_view(episodes: int, **kwargs) -> tuple[int, int]:
    """(images of both streams with the target in view, those whose report is the target's own
    detection), over ``episodes`` PickDense episodes with neighbours overlapping the target, the
    gripper rising into them with its fingers open; no misses and no latency, so that every image
    with the target in view detects it and is reported at once."""
    env = gym.make("berry_env/PickDense-v0", obs_mode="cameras", neighbour_distance_mm=[16, 26], camera_miss_rate=0.0,
                   camera_latency_s=0.0, **FIXED_GATE, **kwargs)
    u = env.unwrapped
    in_view = own = 0
    for seed in range(episodes):
        env.reset(seed=seed)
        for _ in range(40):
            images = [s.images for s in (u.camera_stream, u.container_stream)]
            _, _, term, trunc, _ = env.step(RISE_OPEN)
            for stream, before in zip((u.camera_stream, u.container_stream), images):
                if stream.images > before and stream.last_hidden <= stream.spec.max_hidden:
                    in_view += 1
                    latest = stream.latest
                    own += latest is not None and latest.image_time == u.world.sim_time and latest.identity == 0
            if term or trunc:
                break
    env.close()
    return in_view, own


@pytest.mark.slow
def test_perfect_reidentification_reports_the_target_wherever_the_detector_finds_it():
    """``camera_reidentification="perfect"`` (the ablation switch) reports the target's own
    detection in every image that finds it, outside the gate too; the tracker, in the same scenes,
    reports a neighbour or nothing in some of them.  A bad value is refused by name."""
    in_view, own = _reports_with_the_target_in_view(8, camera_reidentification="perfect")
    assert in_view > 50 and own == in_view, (in_view, own)
    in_view, own = _reports_with_the_target_in_view(8)
    assert in_view > 50 and own < in_view, (in_view, own)
    with pytest.raises(ValueError, match="camera_reidentification"):
        gym.make("berry_env/PickDense-v0", camera_reidentification="oracle")


@pytest.mark.slow
def test_reacquisition_takes_the_one_detection_in_reach_and_refuses_an_ambiguous_image():
    """``camera_reacquire_mm``: with nothing in the gate, the one detection within reach is reported
    and two or more are refused (``only_within``); in PickIsolated, where the target is alone, it
    reports images a narrow gate drops, and never a neighbour.  A bad value is refused by name."""
    from berry_env.perception.camera_model import only_within

    track = np.zeros(3)
    points = [np.array([0.03, 0.0, 0.0]), np.array([0.0, 0.035, 0.0])]
    assert only_within(points, track, 0.04) == -1  # two within reach: ambiguous
    assert only_within(points, track, 0.032) == 0 and only_within(points[1:], track, 0.04) == 0
    assert only_within([], track, 0.04) == -1 and only_within(points, track, 0.02) == -1
    # a 5 mm gate, so that the target's own detections fall outside it
    counters = ("dropped", "swaps", "target_outside_gate")
    plain = _stream_totals("berry_env/PickIsolated-v0", 12, counters, camera_gate_mm=5.0)
    reacquiring = _stream_totals("berry_env/PickIsolated-v0", 12, counters, camera_gate_mm=5.0, camera_reacquire_mm=40.0)
    assert plain["target_outside_gate"] > 0, plain
    assert reacquiring["dropped"] < plain["dropped"] and reacquiring["swaps"] == 0, (plain, reacquiring)
    with pytest.raises(ValueError, match="camera_reacquire_mm"):
        gym.make("berry_env/PickDense-v0", camera_reacquire_mm=-1.0)


def test_the_default_descriptor_confuses_a_neighbour_for_the_target_in_a_fifth_of_pairs():
    """``appearance_sigma``'s stated figure: for unoccluded detections, a neighbour's descriptor lies
    nearer a single image's descriptor of the target than the target's own next one in 20 % of
    pairs (``CameraErrors.descriptor``, 4,000 episodes' draws), fewer with a smaller sigma; the
    noise grows as a berry is hidden."""
    from berry_env.perception.camera_model import CameraErrors, CameraModelSpec

    def pairwise_error(sigma: float, hidden: float = 0.0, pairs: int = 4000) -> float:
        spec = CameraModelSpec(reidentification="appearance", appearance_sigma=sigma)
        rng = np.random.default_rng(0)
        wrong = 0
        for _ in range(pairs):
            errors = CameraErrors.draw(spec, 2, rng)
            template = errors.descriptor(0, 0.0, rng)
            own, other = errors.descriptor(0, hidden, rng), errors.descriptor(1, hidden, rng)
            wrong += float(np.sum((other - template) ** 2)) < float(np.sum((own - template) ** 2))
        return wrong / pairs

    default = pairwise_error(CameraModelSpec().appearance_sigma)
    assert 0.185 < default < 0.215, default
    assert pairwise_error(0.6) < 0.01 < default < pairwise_error(1.45, hidden=0.6)


@pytest.mark.slow
def test_appearance_reidentification_keeps_the_target_where_neighbours_overlap():
    """``camera_reidentification="appearance"``: with a near-exact descriptor, the streams report the
    target's own detection in more of the images that see it than the tracker does in the same
    scenes, and report a neighbour in fewer; with none of the neighbours near (PickIsolated) it
    never reports one.  The descriptors are drawn only under it, so the default's episodes keep
    their bits; a bad value is refused by name."""
    exact = {"camera_reidentification": "appearance", "camera_appearance_sigma": 0.05}
    in_view, own = _reports_with_the_target_in_view(8, **exact)
    tracker_in_view, tracker_own = _reports_with_the_target_in_view(8)
    assert in_view > 50 and own / in_view > tracker_own / tracker_in_view, (own, in_view, tracker_own, tracker_in_view)
    near = {"neighbour_distance_mm": [16, 26], **FIXED_GATE}
    assert _swaps("berry_env/PickDense-v0", 12, **near, **exact)[0] < _swaps("berry_env/PickDense-v0", 12, **near)[0]
    assert _swaps("berry_env/PickIsolated-v0", 6, camera_reidentification="appearance")[0] == 0
    with pytest.raises(ValueError, match="camera_appearance_sigma"):
        gym.make("berry_env/PickDense-v0", camera_appearance_sigma=-1.0)
    with pytest.raises(ValueError, match="camera_appearance_gate_mm"):
        gym.make("berry_env/PickDense-v0", camera_appearance_gate_mm=0.0)


def _lose_both_tracks(u, offset_m: float = 0.1) -> None:
    """Move both streams' tracks ``offset_m`` [m] sideways off the target (the tracker's own state,
    set directly: a track lost as a knocked berry leaves it), so that no detection lies in the gate."""
    for stream in (u.camera_stream, u.container_stream):
        stream._track = stream._track + np.array([offset_m, 0.0, 0.0])


def test_a_lost_track_returns_to_where_the_target_hangs():
    """``camera_track_reset_s`` (1 s by default): a stream that has reported nothing for that long
    puts its track back at the first look's centre, where the target hangs, and reports the target
    again; with 0 (off) a track 100 mm off the target stays lost.  A bad value is refused by name."""
    held = np.array([0.0, 0.0, 0.0, 0.6, -1.0], dtype=np.float32)  # held where it starts, the fingers open
    reports_after = {}
    for reset in (1.0, 0.0):  # no false detections: one may lie in the gate of a lost track
        env = gym.make("berry_env/PickIsolated-v0", obs_mode="cameras", camera_track_reset_s=reset,
                       camera_false_positive_rate=0.0)
        u = env.unwrapped
        env.reset(seed=3)
        _lose_both_tracks(u)
        for _ in range(40):  # 2 s
            env.step(held)
        reports_after[reset] = [-1.0 if s.latest is None else s.latest.image_time  # -1: never reported
                                for s in (u.camera_stream, u.container_stream)]
        env.close()
    assert all(t > 1.0 for t in reports_after[1.0]), reports_after
    assert all(t < 0.5 for t in reports_after[0.0]), reports_after
    with pytest.raises(ValueError, match="camera_track_reset_s"):
        gym.make("berry_env/PickDense-v0", camera_track_reset_s=-1.0)
