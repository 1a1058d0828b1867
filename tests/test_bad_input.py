"""Bad input to every env: actions, gym.make kwargs, geometry, reset options, call order.

Each gets a ValueError (Gymnasium's own errors where Gymnasium checks first) that names the
value, raised before anything changes: a rejected action or reset leaves the env exactly as it
was, which the twin-env tests prove bit for bit (same seed, same valid actions, one env also fed
the rejected input).  Finite actions outside the box are clipped to it.

Decided here: integer arrays (and lists of Python ints) are numbers and accepted; bools, strings
(even "0.5"), bytes, complex numbers, None, dicts and other objects are rejected, as are NumPy
datetimes and masked arrays with masked entries.
"""

import math
import re
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import berry_env
from berry_env import config
from berry_env.envs import base as env_base
from berry_env.envs import harvest_env, pick_env
from berry_env.envs.harvest_env import HarvestEnv
from berry_env.envs.pick_env import BerryPickEnv
from berry_env.gripper.geometry import GripperGeometry

ACTION_SIZE = {env_id: 7 if env_id == berry_env.HARVEST_ENV_ID else 5 for env_id in berry_env.ENV_IDS}

# the files where a bad value may be caught: the validators, never PyBullet, NumPy or the sim
VALIDATORS = ("berry_env/config.py", "berry_env/envs/base.py", "berry_env/gripper/geometry.py",
              "berry_env/tasks/pick.py")


@pytest.fixture(scope="module")
def shared():
    """One env per id for the tests whose input is rejected before anything changes."""
    envs = {}

    def get(env_id):
        if env_id not in envs:
            envs[env_id] = gym.make(env_id)
            envs[env_id].reset(seed=0)
        return envs[env_id]

    yield get
    for env in envs.values():
        env.close()


def _valid_actions(n_steps, size, seed=0):
    """Random actions that never cut, travel or empty (the episode goes on)."""
    a = np.random.default_rng(seed).uniform(-1, 1, (n_steps, size)).astype(np.float32)
    a[:, 4:] = -1.0
    return a


def _same_step(ra, rb):
    obs_a, rew_a, term_a, trunc_a, info_a = ra
    obs_b, rew_b, term_b, trunc_b, info_b = rb
    assert obs_a.tobytes() == obs_b.tobytes()
    assert (np.float64(rew_a).tobytes(), term_a, trunc_a) == (np.float64(rew_b).tobytes(), term_b, trunc_b)
    assert info_a == info_b


def _raised_in_a_validator(excinfo):
    return Path(str(excinfo.traceback[-1].path)).as_posix().endswith(VALIDATORS)


# ---------------------------------------------------------------------------------------- actions
class _Weird:
    def __repr__(self):
        return "<weird>"


def _bad_actions(n):
    """(id, action, regex the message must match): each names the shape, dtype or value."""
    z = [0.0] * n
    masked = np.ma.masked_array(np.zeros(n), mask=[True] + [False] * (n - 1))
    return [
        ("scalar", 0.5, r"shape \(%d,\), got shape \(\): 0\.5" % n),
        ("numpy scalar", np.float32(0.25), r"shape \(%d,\), got shape \(\)" % n),
        ("too short", np.zeros(n - 1), r"shape \(%d,\), got shape \(%d,\)" % (n, n - 1)),
        ("too long", np.zeros(n + 1), r"shape \(%d,\), got shape \(%d,\)" % (n, n + 1)),
        ("empty", [], r"got shape \(0,\)"),
        ("2-D row", np.zeros((1, n)), r"got shape \(1, %d\)" % n),
        ("2-D column", np.zeros((n, 1), np.float32), r"got shape \(%d, 1\)" % n),
        ("nested list", [z], r"got shape \(1, %d\)" % n),
        ("ragged", [[0.0, 0.0]] + z[1:], r"real numbers.*\[\[0\.0, 0\.0\]"),
        ("string", "go", r"real numbers.*str 'go'"),
        ("numeric strings", ["0.5"] * n, r"real numbers.*dtype <U3.*'0\.5'"),
        ("string array", np.array(["1"] * n), r"real numbers.*dtype <U1"),
        ("bytes", b"\x00" * n, r"real numbers.*bytes b'\\x00"),
        ("complex array", np.zeros(n, complex), r"real numbers.*dtype complex128"),
        ("complex in a list", [0.5j] + z[1:], r"real numbers.*dtype complex128.*0\.5j"),
        ("dict", {"mount": [0, 0, 0], "servo": 0}, r"real numbers.*dict \{'mount'"),
        ("None", None, r"real numbers.*NoneType None"),
        ("None in a list", z[:-1] + [None], r"real numbers.*got None at \(flat\) index %d" % (n - 1)),
        ("object array", np.array([_Weird()] * n), r"real numbers.*got <weird> at \(flat\) index 0"),
        ("set", set(range(n)), r"real numbers.*set \{0, 1"),
        ("bool array", np.ones(n, bool), r"real numbers.*booleans.*True"),
        ("bool in a list", [True] + z[1:], r"real numbers.*a bool in \[True, 0\.0"),
        ("numpy bool in a list", z[:2] + [np.bool_(False)] + z[3:], r"a bool in"),
        ("datetime array", np.zeros(n, "datetime64[s]"), r"real numbers.*dtype datetime64\[s\]"),
        ("masked entry", masked, r"masked entries"),
        ("int beyond float64", [10**400] + z[1:], r"finite.*too large for a float at \(flat\) index 0: 1000"),
        ("several non-finite", [np.nan] + z[1:2] + [np.inf] + z[3:], r"index \[0, 2\] \(action\[0\] = nan, action\[2\] = inf\)"),
    ]


@pytest.mark.parametrize("case", range(len(_bad_actions(5))), ids=[c[0] for c in _bad_actions(5)])
def test_bad_action_is_a_value_error_naming_it(env_id, case, shared):
    name, action, match = _bad_actions(ACTION_SIZE[env_id])[case]
    env = shared(env_id)
    with pytest.raises(ValueError, match=match) as excinfo:
        env.step(action)
    assert _raised_in_a_validator(excinfo)
    assert len(str(excinfo.value)) < 800  # the value is named, not dumped


@pytest.mark.parametrize("value, text", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_non_finite_action_names_index_and_value(env_id, value, text, shared):
    env = shared(env_id)
    n = ACTION_SIZE[env_id]
    for i in range(n):
        for kind in (np.float32, np.float64, list):
            a = np.zeros(n, np.float64)
            a[i] = value
            a = a.tolist() if kind is list else a.astype(kind)
            with pytest.raises(ValueError, match=rf"finite: NaN or Inf at index \[{i}\] \(action\[{i}\] = {text}\)"):
                env.step(a)


@pytest.mark.skipif(np.finfo(np.longdouble).max <= np.finfo(np.float64).max, reason="longdouble is float64 here")
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_longdouble_beyond_float64_is_not_finite(shared):
    env = shared("berry_env/PickIsolated-v0")
    a = np.zeros(5, np.longdouble)
    a[3] = np.finfo(np.longdouble).max
    with pytest.raises(ValueError, match=r"finite: NaN or Inf at index \[3\] \(action\[3\] = inf\)"):
        env.step(a)


def _rejects_for(n):
    """A rotation of bad actions fed between the valid steps."""
    bad = [c[1] for c in _bad_actions(n)]
    for i in range(n):
        for v in (np.nan, np.inf, -np.inf):
            a = np.zeros(n, np.float32)
            a[i] = v
            bad.append(a)
    return bad


def test_rejected_actions_leave_the_episode_unchanged(env_id, make_env):
    """The env that also got every bad action steps bit-identically to its twin, RNG included."""
    n = ACTION_SIZE[env_id]
    a, b = make_env(env_id), make_env(env_id)
    obs_a, _ = a.reset(seed=7)
    obs_b, _ = b.reset(seed=7)
    assert obs_a.tobytes() == obs_b.tobytes()
    bad = _rejects_for(n)
    actions = _valid_actions(12, n, seed=1)
    for k, act in enumerate(actions):
        for rejected in bad[k::len(actions)]:  # every bad action once over the episode
            with pytest.raises(ValueError):
                a.step(rejected)
        _same_step(a.step(act), b.step(act))
    cut = np.zeros(n, np.float32)
    cut[4] = 1.0  # the cut sequence, and (Pick) the end of the episode, in both
    with pytest.raises(ValueError):
        a.step(np.full(n, np.nan))
    _same_step(a.step(cut), b.step(cut))
    # the next episode, seeded from the env's own RNG, is the same too
    obs_a, info_a = a.reset()
    obs_b, info_b = b.reset()
    assert obs_a.tobytes() == obs_b.tobytes() and info_a == info_b
    for act in _valid_actions(5, n, seed=2):
        _same_step(a.step(act), b.step(act))


def _twin_envs(make_env, env_id, seed):
    """Two envs of ``env_id``, both reset with ``seed``: one gets the odd input, the other its plain twin."""
    a, b = make_env(env_id), make_env(env_id)
    a.reset(seed=seed)
    b.reset(seed=seed)
    return a, b


def test_integer_and_other_real_actions_act_like_floats(env_id, make_env):
    """Ints, lists, tuples and every NumPy real dtype are numbers: bit-identical to float64."""
    n = ACTION_SIZE[env_id]
    a, b = _twin_envs(make_env, env_id, seed=3)
    rng = np.random.default_rng(4)
    kinds = [
        lambda v: v.astype(np.int64), lambda v: v.astype(np.int8), lambda v: v.astype(np.int32).tolist(),
        lambda v: tuple(int(x) for x in v), lambda v: v.astype(np.float16), lambda v: v.astype(np.longdouble),
        lambda v: v.astype(object), lambda v: [np.float32(x) for x in v], lambda v: v.tolist(),
        lambda v: np.ma.masked_array(v, mask=False), lambda v: v[::-1].copy()[::-1],  # a non-contiguous view
    ]
    for k in range(3 * len(kinds)):
        v = rng.integers(-1, 2, n).astype(np.float64)
        v[4:] = -1.0
        _same_step(a.step(kinds[k % len(kinds)](v)), b.step(v))
    # unsigned: 0 and 1 only, with the cut/travel/empty commands at 0 (below the 0.5 threshold)
    v = np.array([1, 0, 1, 1] + [0] * (n - 4), dtype=np.uint8)
    _same_step(a.step(v), b.step(v.astype(np.float64)))


def test_finite_actions_outside_the_box_are_clipped(env_id, make_env):
    n = ACTION_SIZE[env_id]
    a, b = _twin_envs(make_env, env_id, seed=5)
    rng = np.random.default_rng(6)
    for k in range(15):
        big = rng.uniform(-20, 20, n)
        big[4:] = -rng.uniform(1, 50, n - 4)  # keep cut/travel/empty off: below -1, clipped to -1
        if k % 3 == 0:
            big[:4] = rng.choice([5.0, -7.0, 1e30, -np.finfo(np.float32).max], 4)
        big = big.astype(np.float32)
        _same_step(a.step(big), b.step(np.clip(big, -1, 1)))
    # 5.0 acts as 1.0 and -7 as -1, as plain Python lists and a huge Python int too
    _same_step(a.step([5.0, -7.0, 5.0, -7.0] + [-7.0] * (n - 4)), b.step([1.0, -1.0, 1.0, -1.0] + [-1.0] * (n - 4)))
    _same_step(a.step([10**30, 0, 0, 5] + [-(10**30)] * (n - 4)), b.step([1.0, 0, 0, 1.0] + [-1.0] * (n - 4)))
    # a cut command of 5.0 runs the cut sequence exactly as 1.0 does
    cut_big, cut = np.zeros(n), np.zeros(n)
    cut_big[4], cut[4] = 5.0, 1.0
    _same_step(a.step(cut_big), b.step(cut))


def test_clipping_and_rejection_are_documented():
    for doc in (pick_env.__doc__, harvest_env.__doc__):
        assert re.search(r"outside \[-1, 1\] are\s+clipped", doc)
        assert "ValueError" in doc
    assert "integer dtype" in pick_env.__doc__  # ints are accepted, and documented so


# ------------------------------------------------------------------------------- call order
def test_step_before_reset(env_id):
    env = gym.make(env_id)
    try:
        with pytest.raises(gym.error.ResetNeeded):  # Gymnasium's OrderEnforcing wrapper
            env.step(np.zeros(ACTION_SIZE[env_id]))
        with pytest.raises(RuntimeError, match=r"reset\(\) was never called"):
            env.unwrapped.step(np.zeros(ACTION_SIZE[env_id]))
        env.reset(seed=0)
        env.step(np.zeros(ACTION_SIZE[env_id]))
    finally:
        env.close()


def _run_to_termination(env, env_id):
    n = ACTION_SIZE[env_id]
    if env_id == berry_env.HARVEST_ENV_ID:  # one cluster of one berry: cut it, then empty the container
        env.reset(seed=0, options={"clusters": [1, 1], "neighbours": [0, 0]})
        plan = [4, 6, 6, 6]
    else:
        env.reset(seed=0)
        plan = [4]
    for channel in plan:
        a = np.zeros(n)
        a[channel] = 1.0
        _, _, terminated, _, _ = env.step(a)
        if terminated:
            return
    raise AssertionError("the episode did not terminate")


def test_step_after_termination(env_id, make_env):
    env = make_env(env_id)
    _run_to_termination(env, env_id)
    n = ACTION_SIZE[env_id]
    for action in (np.zeros(n), np.full(n, np.nan), "go"):  # the order error comes first
        with pytest.raises(RuntimeError, match=r"episode has ended.*call reset\(\)"):
            env.step(action)
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(obs))
    env.step(np.full(n, -1.0))


# ----------------------------------------------------------------------------- gym.make kwargs
MAKE_CASES = [
    # unknown names
    ({"neighbors": [1, 2]}, r"unknown keyword argument\(s\) \['neighbors'\].*'neighbours'"),
    ({"seed": 3}, r"unknown keyword argument\(s\) \['seed'\]"),
    ({"Obs_mode": "default"}, r"unknown keyword argument\(s\) \['Obs_mode'\]"),
    # ill-typed known ones
    ({"obs_mode": 3}, r"obs_mode=3"),
    ({"obs_mode": None}, r"obs_mode=None"),
    ({"reward_type": None}, r"reward_type=None is not one of"),
    ({"reward_type": ["dense"]}, r"reward_type=\['dense'\]"),
    ({"scene": 5}, r"scene must be .* got 5"),
    ({"scene": None}, r"scene must be .* got None"),
    ({"scene": "pick_denser"}, r"unknown scene 'pick_denser'"),
    ({"neighbours": "many"}, r"gym.make kwargs: neighbours = 'many' must be \[low, high\]"),
    ({"neighbours": 4}, r"neighbours = 4 must be \[low, high\]"),
    ({"neighbours": [9, 4]}, r"neighbours = \[9, 4\] is an empty range \(low > high\)"),
    ({"neighbours": [1, 2, 3]}, r"neighbours = \[1, 2, 3\] must be \[low, high\]"),
    ({"neighbours": [True, 2]}, r"neighbours = \[True, 2\] must be \[low, high\], two finite numbers"),
    ({"neighbours": ["1", "5"]}, r"neighbours = \['1', '5'\]"),
    ({"stem_length_mm": [50]}, r"stem_length_mm = \[50\] must be \[low, high\]"),
    ({"stem_length_mm": (50, 60, 70)}, r"stem_length_mm = \(50, 60, 70\)"),
    ({"stem_length_mm": None}, r"stem_length_mm = None"),
    ({"sunlight": [0.2, float("nan")]}, r"sunlight = \[0\.2, nan\] must be \[low, high\], two finite numbers"),
    ({"sunlight": [float("-inf"), 0.2]}, r"sunlight = \[-inf, 0\.2\]"),
    ({"sunlight": [-0.5, 0.2]}, r"sunlight = \[-0\.5, 0\.2\] is outside \[0, 1\]"),
    ({"sunlight": [0.5, 1.5]}, r"sunlight = \[0\.5, 1\.5\] is outside \[0, 1\]"),
    ({"unripe_fraction": True}, r"unripe_fraction = True must be a number in \[0, 1\]"),
    ({"unripe_fraction": np.bool_(False)}, r"unripe_fraction = np\.False_"),
    ({"unripe_fraction": "0.5"}, r"unripe_fraction = '0\.5'"),
    ({"container_capacity": "5"}, r"container_capacity = '5' must be an integer"),
    ({"container_capacity": True}, r"container_capacity = True must be an integer"),
    ({"container_capacity": 2.5}, r"container_capacity = 2\.5 must be an integer"),
    ({"container_capacity": 0}, r"container_capacity = 0 is outside \[1, 100\]"),
    ({"sunlight_std": -0.1}, r"sunlight_std = -0\.1 must be a finite number >= 0"),
    ({"drop_height_mm": -1}, r"drop_height_mm = -1 must be a finite number > 0"),
    ({"bruise_force_n": 0}, r"bruise_force_n = 0 must be a finite number > 0"),
    ({"sunlight_time_constant_s": float("inf")}, r"sunlight_time_constant_s = inf"),
    # impossible scenes (before: errors at reset, some from deep in the sim or PyBullet)
    ({"leaf_size_mm": [-10, 5]}, r"leaf_size_mm = \[-10, 5\] is outside \(0, 300\]"),
    ({"leaf_size_mm": [0, 0]}, r"leaf_size_mm = \[0, 0\] is outside \(0, 300\]"),
    ({"ripe_diameter_mm": [-5, 30]}, r"ripe_diameter_mm = \[-5, 30\] is outside \[10, 60\]"),
    ({"ripe_diameter_mm": [200, 300]}, r"ripe_diameter_mm = \[200, 300\] is outside"),
    ({"ripe_diameter_mean_mm": 1e9}, r"ripe_diameter_mean_mm = 1000000000\.0 is outside"),
    ({"stem_length_mm": [-5, 0]}, r"stem_length_mm = \[-5, 0\] is outside \[20, 300\]"),
    ({"stem_diameter_mm": [0, 0]}, r"stem_diameter_mm = \[0, 0\] is outside"),
    ({"clusters": [0, 0]}, r"clusters = \[0, 0\] is outside \[1, 8\]"),
    ({"clusters": [8, 8]}, r"clusters = \[8, 8\] with cluster_spacing_mm = \[120\.0, 150\.0\].*row"),
    ({"cluster_spacing_mm": [0, 10]}, r"cluster_spacing_mm = \[0, 10\] is outside \[60, 400\]"),
    ({"neighbours": [1000, 1000]}, r"neighbours = \[1000, 1000\] is outside \[0, 30\]"),
    ({"neighbour_distance_mm": [-30, -24]}, r"neighbour_distance_mm = \[-30, -24\] is outside"),
    ({"berry_tilt_deg": [0, 720]}, r"berry_tilt_deg = \[0, 720\] is outside \[0, 90\]"),
    ({"target_offset_mm": [0, 1000]}, r"target_offset_mm = \[0, 1000\] is outside \[0, 150\]"),
    ({"start_below_mm": [-50, 10]}, r"start_below_mm = \[-50, 10\] is outside \[0, 200\]"),
    ({"detection_sigma_mm": 1e6}, r"detection_sigma_mm = 1000000\.0 is outside \[0, 100\]"),
    # sensor settings
    ({"led_filter": 1}, r"led_filter = 1 must be true or false"),
    ({"read_noise": -1}, r"read_noise = -1 must be a finite number >= 0"),
    ({"read_noise": float("nan")}, r"read_noise = nan"),
    ({"full_sun_ambient": "600"}, r"full_sun_ambient = '600'"),
    ({"falloff_exponent": 1.5}, r"falloff_exponent = 1\.5 is outside \(2, 20\]"),
    ({"adc_full_scale": 0}, r"adc_full_scale = 0 is outside \[1, "),
    ({"adc_full_scale": 1023.5}, r"adc_full_scale = 1023\.5 must be an integer"),
    ({"calibration": None}, r"calibration = None must be one of \['measured', 'ideal'\]"),
    ({"calibration": ["measured"]}, r"calibration = \['measured'\] must be one of"),
    # geometry: ill-typed, unknown, impossible
    ({"geometry": 5}, r"geometry must be a GripperGeometry or a dict of its fields, got 5"),
    ({"geometry": "default"}, r"geometry must be .* got 'default'"),
    ({"geometry": [0.05]}, r"geometry must be .* got \[0\.05\]"),
    ({"geometry": {"finger_lenght": 0.065}}, r"geometry: unknown field\(s\) \['finger_lenght'\]; valid fields: .*'finger_length'"),
    ({"geometry": {"finger_length": -1}}, r"finger_length must be a finite number > 0, got -1"),
    ({"geometry": {"finger_length": True}}, r"geometry: finger_length = True must be a finite number"),
    ({"geometry": {"finger_length": "0.065"}}, r"geometry: finger_length = '0\.065' must be a finite number"),
    ({"geometry": {"min_servo_angle": None}}, r"geometry: min_servo_angle = None"),
    ({"geometry": {"cable_guide_y": float("nan")}}, r"geometry: cable_guide_y = nan"),
    ({"geometry": {"servo_horn_angle": float("inf")}}, r"geometry: servo_horn_angle = inf"),
    ({"geometry": {"ir_sensor_azimuths": (1.0, 2.0)}}, r"ir_sensor_azimuths = \(1\.0, 2\.0\) must be three finite angles"),
    ({"geometry": {"ir_sensor_azimuths": (0.0, 1.0, float("nan"))}}, r"ir_sensor_azimuths = \(0\.0, 1\.0, nan\)"),
    ({"geometry": {"ir_sensor_azimuths": (0.0, 0.0, 0.0)}}, r"ir_sensor_azimuths .* must be 120 deg apart"),
    ({"geometry": {"finger_length": 0.03}}, r"finger_length 30\.00 mm must exceed joint_circle_radius 50\.00 mm"),
    ({"geometry": {"max_opening_radius": 0.06}}, r"max_opening_radius 60\.00 mm must be below joint_circle_radius"),
    ({"geometry": {"finger_thickness": 0.01}}, r"finger ring is 120\.0 mm wide, more than body_width"),
    ({"geometry": {"cutter_ratio": 10.0}}, r"cutter_ratio 10\.0 .* turns the blades 300\.0 deg, more than 180 deg"),
    ({"geometry": {"min_servo_angle": -3.0}}, r"servo travel from min_servo_angle -171\.89 deg .* more than a servo's 180 deg"),
    ({"geometry": {"finger_width": 0.2}}, r"finger_width 200\.00 mm is more than a sixth of the joint circle"),
    ({"geometry": {"servo_horn_angle": math.radians(30.0)}}, r"servo_horn_angle, .* = .*0\.5235.* does not lengthen the cable steadily"),
    ({"geometry": GripperGeometry(cutter_ratio=10.0)}, r"cutter_ratio 10\.0"),
    # reward weights
    ({"success_weight": float("nan")}, r"reward weight success_weight must be a finite number, got nan"),
    ({"damage_weight": "2"}, r"reward weight damage_weight must be a finite number, got '2'"),
    ({"time_weight": None}, r"reward weight time_weight must be a finite number, got None"),
    ({"alignment_weight": True}, r"reward weight alignment_weight must be a finite number, got True"),
    ({"swallow_weight": float("inf")}, r"reward weight swallow_weight .* got inf"),
    ({"failure_weight": -1.0}, r"reward weight failure_weight = -1\.0 must be >= 0"),
]


@pytest.mark.parametrize("kwargs, match", MAKE_CASES, ids=[repr(c[0])[:60] for c in MAKE_CASES])
def test_bad_make_kwarg_fails_at_make_naming_key_and_value(env_id, kwargs, match, monkeypatch):
    """Raised by a validator inside gym.make, before a PyBullet world is built."""
    built = []
    monkeypatch.setattr(env_base, "BerryWorld", lambda *a, **k: built.append(1) or pytest.fail("world built"))
    with pytest.raises(ValueError, match=match) as excinfo:
        gym.make(env_id, **kwargs)
    assert _raised_in_a_validator(excinfo), excinfo.traceback[-1]
    assert not built


@pytest.mark.parametrize("cls", [BerryPickEnv, HarvestEnv])
@pytest.mark.parametrize("render_mode", [1, ["rgb_array"], "ascii"])
def test_bad_render_mode_names_it(cls, render_mode):
    with pytest.raises(ValueError, match=re.escape(f"render_mode={render_mode!r}")):
        cls(render_mode=render_mode)


@pytest.mark.filterwarnings("ignore:.*not in the possible render_modes")  # Gymnasium's warning for "ascii"
@pytest.mark.parametrize("render_mode", [1, 2.5, ["rgb_array"], "ascii"])
def test_bad_render_mode_through_gym_make_names_it(env_id, render_mode):
    # gym.make tests the mode against metadata["render_modes"] before the env's own check, and
    # would otherwise end in an AttributeError ('int' object has no attribute 'endswith')
    with pytest.raises(ValueError, match=re.escape(f"render_mode={render_mode!r}")):
        gym.make(env_id, render_mode=render_mode)


def test_human_render_mode_without_a_display_is_an_error_not_an_exit(env_id, monkeypatch):
    # without this check PyBullet's GUI connection ends the whole process ("cannot connect to X server")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RuntimeError, match="render_mode='human'.*DISPLAY is not set.*rgb_array"):
        gym.make(env_id, render_mode="human")


def test_numpy_numbers_are_accepted_as_config_values(make_env):
    env = make_env("berry_env/PickCluster-v0", neighbours=np.array([2, 2]), unripe_fraction=np.float32(0.0),
                   ripe_diameter_mm=(np.int64(40), np.float64(40.0)), success_weight=np.float32(5.0))
    env.reset(seed=0)
    world = env.unwrapped.world
    assert len(world.berries) == 3 and all(b.spec.ripe for b in world.berries)
    assert env.unwrapped.scene_config["neighbours"] == [2, 2]
    assert type(env.unwrapped.scene_config["unripe_fraction"]) is float


# ------------------------------------------------------------------------------ reset options
RESET_CASES = [
    ({"neighbors": [1, 2]}, r"reset\(options=\.\.\.\): unknown key\(s\) \['neighbors'\]; valid keys: .*'neighbours'"),
    ({"led_filter": False}, r"unknown key\(s\) \['led_filter'\]"),  # a sensor setting: gym.make only
    ({"obs_mode": "privileged"}, r"unknown key\(s\) \['obs_mode'\]"),
    ({1: 2}, r"unknown key\(s\) \[1\]"),
    ({"neighbours": "many"}, r"reset\(options=\.\.\.\): neighbours = 'many' must be \[low, high\]"),
    ({"neighbours": [1, 2, 3]}, r"neighbours = \[1, 2, 3\] must be \[low, high\]"),
    ({"sunlight": [0.5]}, r"sunlight = \[0\.5\] must be \[low, high\]"),
    ({"sunlight": [0.9, 0.1]}, r"sunlight = \[0\.9, 0\.1\] is an empty range"),
    ({"sunlight": [0.1, float("nan")]}, r"sunlight = \[0\.1, nan\]"),
    ({"leaves": [True, False]}, r"leaves = \[True, False\]"),
    ({"stem_length_mm": ["50", "60"]}, r"stem_length_mm = \['50', '60'\]"),
    ({"unripe_fraction": None}, r"unripe_fraction = None"),
    ({"container_capacity": 0}, r"container_capacity = 0 is outside"),
    ({"start_below_mm": [-10, 0]}, r"start_below_mm = \[-10, 0\] is outside"),
    ({"clusters": [0, 0]}, r"clusters = \[0, 0\] is outside"),
    ({"clusters": [7, 7], "cluster_spacing_mm": [150, 150]}, r"clusters = \[7, 7\] with cluster_spacing_mm = \[150\.0, 150\.0\]"),
    ({"neighbours": [0, 0], "sunlight": [2, 2]}, r"sunlight = \[2, 2\] is outside \[0, 1\]"),  # one bad key of two
    ([], r"reset\(options=\.\.\.\): expected a mapping \(dict\) of settings, got list \[\]"),
    ("neighbours", r"expected a mapping .* got str 'neighbours'"),
    ([("neighbours", [0, 0])], r"expected a mapping .* got list"),
    (0, r"expected a mapping .* got int 0"),
    (True, r"expected a mapping .* got bool True"),
]


@pytest.mark.parametrize("options, match", RESET_CASES, ids=[repr(c[0])[:60] for c in RESET_CASES])
def test_bad_reset_options_name_key_and_value(env_id, options, match, shared):
    env = shared(env_id)
    with pytest.raises(ValueError, match=match) as excinfo:
        env.reset(seed=1, options=options)
    assert _raised_in_a_validator(excinfo)


def test_rejected_resets_change_nothing(env_id, make_env):
    """After every bad reset: the episode under way goes on unchanged, the RNG was not reseeded,
    and a valid reset with a seed is the same as a fresh env's."""
    n = ACTION_SIZE[env_id]
    a, b = _twin_envs(make_env, env_id, seed=3)
    steps = iter(_valid_actions(len(RESET_CASES) + 1, n, seed=8))
    act = next(steps)
    _same_step(a.step(act), b.step(act))
    for options, _ in RESET_CASES:
        with pytest.raises(ValueError):
            a.reset(seed=99, options=options)
        act = next(steps)
        _same_step(a.step(act), b.step(act))
    for bad_seed in (1.5, "7", -1):  # Gymnasium's own check of the seed, after the options
        with pytest.raises(gym.error.Error, match="Seed must be"):
            a.unwrapped.reset(seed=bad_seed)
    obs_a, info_a = a.reset()  # unseeded: continues the RNG, which no rejected reset touched
    obs_b, info_b = b.reset()
    assert obs_a.tobytes() == obs_b.tobytes() and info_a == info_b
    fresh = make_env(env_id)
    obs_a, info_a = a.reset(seed=5, options={"sunlight": [0.3, 0.3]})
    obs_f, info_f = fresh.reset(seed=5, options={"sunlight": [0.3, 0.3]})
    assert obs_a.tobytes() == obs_f.tobytes() and info_a == info_f
    for act in _valid_actions(5, n, seed=9):
        _same_step(a.step(act), fresh.step(act))


# ------------------------------------------------------------------ the limits are all usable
def _extreme_options():
    out = []
    for key, (lo, hi, _) in config.SCENE_LIMITS.items():
        kind = config.SCENE_SCHEMA[key]
        if isinstance(lo, tuple):
            lo = lo[0] + (1 if kind == "irange" else 1e-3 * hi)
        for v in (lo, hi):
            opt = {key: [v, v] if kind in ("range", "irange") else v}
            if key == "clusters" and v == hi:  # the row must stay within MAX_ROW_LENGTH_MM
                opt["cluster_spacing_mm"] = [100, 100]
            if key == "cluster_spacing_mm":
                opt["clusters"] = [3, 3]
            out.append(opt)
    return out


@pytest.mark.parametrize("env_id", ["berry_env/PickDense-v0",
                                    pytest.param(berry_env.HARVEST_ENV_ID, marks=pytest.mark.slow)])
def test_every_limit_value_gives_a_working_episode(env_id, make_env):
    """The limits reject only what cannot work: each key at each end resets and steps."""
    env = make_env(env_id)
    n = ACTION_SIZE[env_id]
    for options in _extreme_options():
        obs, _ = env.reset(seed=1, options=options)
        for act in _valid_actions(8, n, seed=2):
            obs, reward, *_ = env.step(act)
        cut = np.zeros(n)
        cut[4] = 1.0
        obs, reward, *_ = env.step(cut)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward), options
        assert env.unwrapped.world.bodies_inside_world(), options
