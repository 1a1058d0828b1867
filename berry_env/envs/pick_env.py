"""``berry_env/Pick*-v0``: pick one target berry with the cable-driven gripper.

Each episode starts with the gripper below the camera's detection of the
target, fingers closed.  It ends when the cut sequence has run (terminated) or
at the time limit (truncated, by the registered ``max_episode_steps``).

**Action** ``Box(-1, 1, (5,), float32)``:

0-2. mount velocity x, y, z in the world frame, as a fraction of
     ``MountSpec.search_speed`` (0.1 m/s); the mount follows it under its
     acceleration limit and stops at the workspace boundary;
3.   servo command: the finger opening's servo target, -1 = closed (phi = 0),
     +1 = fully open (phi = 28.3 deg, r = 40 mm); the servo moves at its speed limit;
4.   cut command: > 0.5 runs the device's close-fingers-then-cut sequence inside
     this step (fingers close, blades close and cut, blades open, the berry drops
     into the container); the episode then ends.

Finite actions outside [-1, 1] are clipped to it (5.0 acts exactly as 1.0).  An
action must be 5 real numbers: any float or integer dtype (or a list of Python
numbers) is accepted; another shape, NaN or Inf, and entries that are not real
numbers (bools, strings, complex, None, other objects) raise ValueError naming
the value, before anything in the env changes: the episode goes on as if that
step had not been called.

**Observation** (``obs_mode="default"``), ``Box(float32, (13,))``, only what the real
gripper and camera give:

0-2.  the three filtered IR readings (sensors 1, 2, 3), ADC counts / full scale;
3.    the servo angle phi / phi_max (negative while the cutter runs);
4-6.  the gripper origin's displacement from the detected target (its shoulder
      centre), world frame, / 0.35 m;
7.    the detected shoulder diameter / 60 mm;
8-10. the mount's velocity / search speed (the arm knows it);
11.   1.0 once the cut sequence has run, else 0.0;
12.   elapsed time / time limit, saturating at 1.

``obs_mode="privileged"`` appends 20 values of simulator state (for critics and
debugging): the target's shoulder centre relative to the gripper (3, / 0.35 m),
its true diameter (/ 60 mm), the true beam distances (3, / 60 mm, 1 = nothing),
the 3 nearest other berries' shoulder centres relative to the gripper (9, / 0.35 m,
0 where absent), whether the target hangs, is inside the ring, is damaged, and
the number of other berries inside the ring / 10; all clipped to [-1, 1].
``obs_mode="depth"`` gives a Dict with the default vector under ``"state"`` and a
48 x 48 depth image from a camera in the container looking up through the
fingers under ``"depth"`` (uint8, 1 x 48 x 48, 0-255 for 0-0.3 m).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from berry_env import config as cfgmod
from berry_env import portable_math as pm
from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry
from berry_env.gripper.kinematics import cable_length
from berry_env.perception.ir_sensor import DEFAULT_IR_SPEC, IRSensorSpec
from berry_env.sim.scene import sample_scene, scene_capacity
from berry_env.sim.specs import MaterialSpec, MountSpec, ServoSpec, SimSpec
from berry_env.sim.world import FINGER_SETTLE_TIME, SETTLE_TIME, BerryWorld
from berry_env.tasks.pick import REWARD_TERMS, RewardWeights, inside_ring_all, outcome, step_reward

OBS_MODES = ("default", "privileged", "depth")
REWARD_TYPES = ("dense", "sparse")
DEFAULT_OBS_SIZE = 13
PRIVILEGED_EXTRA = 20
DISPLACEMENT_SCALE = 0.35  # [m]
DIAMETER_SCALE = 0.060  # [m]
BEAM_SCALE = 0.060  # [m]
DEPTH_FAR = 0.30  # [m]
DEPTH_SIZE = 48  # [px] SB3's default CnnPolicy needs at least 36 x 36
CUT_THRESHOLD = 0.5
"""The cut command (action[4]) above which the cut sequence runs.  Ours: above 0, a
uniformly random policy would end half its episodes on the first step."""
TIME_LIMIT_S = 15.0
"""[s] sim time of an episode (300 steps of 50 ms): twice the paper's 7.49 s per berry."""

RENDER_WIDTH, RENDER_HEIGHT = 320, 240

_CONSTRUCTOR_KWARGS = (
    "render_mode", "obs_mode", "reward_type", "scene", "geometry",
    *(f for f in RewardWeights.__dataclass_fields__),
)


_DEFAULT_MOUNT = MountSpec()

_GEOMETRY_FIELDS = tuple(f.name for f in dataclasses.fields(GripperGeometry))


def _short(value: Any, limit: int = 200) -> str:
    """``repr(value)``, cut to ``limit`` characters (error messages name the value, not a megabyte of it)."""
    try:
        text = repr(value)
    except Exception:  # pragma: no cover - a repr that raises
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 5] + " ...>"


def _is_real(value: Any) -> bool:
    """A Python or NumPy int or float (not a bool, a string or a complex number)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def resolve_geometry(geometry: GripperGeometry | Mapping | None) -> GripperGeometry:
    """The env's ``geometry`` kwarg as a checked GripperGeometry: ``None`` (the default design), a
    GripperGeometry, or a dict of some of its fields (the rest default).

    ValueError, naming the field and the value, for an unknown field, a value that is not a finite
    number (bools and strings included), and a mechanism that cannot work (GripperGeometry's own
    checks, and these: servo travel over 180 deg, blade stroke over 180 deg, fingers wider than a
    sixth of the joint circle, active fingers not 120 deg apart, a cable that does not lengthen
    steadily as the servo opens the fingers).
    """
    if geometry is None:
        return DEFAULT_GEOMETRY
    if isinstance(geometry, GripperGeometry):
        values = {name: getattr(geometry, name) for name in _GEOMETRY_FIELDS}
    elif isinstance(geometry, Mapping):
        unknown = [k for k in geometry if k not in _GEOMETRY_FIELDS]
        if unknown:
            raise ValueError(f"geometry: unknown field(s) {unknown}; valid fields: {sorted(_GEOMETRY_FIELDS)}")
        values = dict(geometry)
    else:
        raise ValueError(f"geometry must be a GripperGeometry or a dict of its fields, got {_short(geometry)}")
    for name, value in values.items():
        if name == "ir_sensor_azimuths":
            if not (isinstance(value, (tuple, list)) and len(value) == 3
                    and all(cfgmod.is_number(v) for v in value)):
                raise ValueError(f"geometry: ir_sensor_azimuths = {_short(value)} must be three finite angles [rad]")
            values[name] = tuple(float(v) for v in value)
        elif not cfgmod.is_number(value):
            raise ValueError(f"geometry: {name} = {_short(value)} must be a finite number (SI units: m, rad)")
    if not isinstance(geometry, GripperGeometry):
        geometry = GripperGeometry(**values)  # its __post_init__ checks the mechanism, naming the value
    g = geometry
    if g.max_servo_angle - g.min_servo_angle > math.pi:
        raise ValueError(
            f"impossible geometry: servo travel from min_servo_angle {math.degrees(g.min_servo_angle):.2f} deg to "
            f"max_servo_angle {math.degrees(g.max_servo_angle):.2f} deg is more than a servo's 180 deg"
        )
    if g.max_cutter_angle > math.pi:
        raise ValueError(
            f"impossible geometry: cutter_ratio {g.cutter_ratio!r} x -min_servo_angle "
            f"{math.degrees(-g.min_servo_angle):.2f} deg turns the blades {math.degrees(g.max_cutter_angle):.1f} deg, "
            "more than 180 deg"
        )
    if 6.0 * g.finger_width > 2.0 * math.pi * g.joint_circle_radius:
        raise ValueError(
            f"impossible geometry: finger_width {g.finger_width * 1e3:.2f} mm is more than a sixth of the joint "
            f"circle ({2.0 * math.pi * g.joint_circle_radius / 6.0 * 1e3:.2f} mm): the six fingers would overlap"
        )
    az = np.sort(np.mod(g.ir_sensor_azimuths, 2.0 * math.pi))
    gaps = np.diff(np.append(az, az[0] + 2.0 * math.pi))
    if not np.allclose(gaps, 2.0 * math.pi / 3.0, atol=1e-6):
        raise ValueError(
            f"impossible geometry: ir_sensor_azimuths {g.ir_sensor_azimuths!r} must be 120 deg apart "
            "(the six fingers alternate active and cover every 60 deg)"
        )
    phi = np.linspace(0.0, g.max_servo_angle, 65)
    if not np.all(np.diff(cable_length(phi, g)) > 0.0):
        raise ValueError(
            "impossible geometry: the cable geometry (servo_horn_radius, servo_horn_angle, cable_guide_x, "
            f"cable_guide_y = {g.servo_horn_radius!r}, {g.servo_horn_angle!r}, {g.cable_guide_x!r}, "
            f"{g.cable_guide_y!r}) does not lengthen the cable steadily from phi = 0 to max_servo_angle: "
            "the fingers would not open monotonically"
        )
    return geometry


def decode_observation(obs, ir_spec: IRSensorSpec | None = None, geometry: GripperGeometry = DEFAULT_GEOMETRY) -> dict:
    """The default observation vector (the first 13 values) in SI units, as a controller reads it.

    Returns ``ir_counts`` (3, ADC counts), ``servo_angle`` [rad], ``displacement`` (3, [m]: gripper
    origin minus the detected target's shoulder centre), ``detected_diameter`` [m],
    ``mount_velocity`` (3, [m/s]), ``cut_done`` (bool) and ``elapsed`` (fraction of the time limit).
    """
    o = np.asarray(obs, dtype=np.float64)
    full_scale = (ir_spec or DEFAULT_IR_SPEC).adc_full_scale
    return {
        "ir_counts": o[0:3] * full_scale,
        "servo_angle": float(o[3]) * geometry.max_servo_angle,
        "displacement": o[4:7] * DISPLACEMENT_SCALE,
        "detected_diameter": float(o[7]) * DIAMETER_SCALE,
        "mount_velocity": o[8:11] * _DEFAULT_MOUNT.search_speed,
        "cut_done": bool(o[11] > 0.5),
        "elapsed": float(o[12]),
    }


class _RenderModes(list):
    """The render modes: a list whose ``in`` raises ValueError, naming the value, for a
    render_mode that is neither None nor a string.  ``gym.make`` tests
    ``render_mode not in metadata["render_modes"]`` before it builds the env and then calls
    ``render_mode.endswith``, an AttributeError for ``render_mode=1``; this gives the env's own
    error there instead."""

    def __contains__(self, value) -> bool:
        if value is not None and not isinstance(value, str):
            raise ValueError(f"render_mode={value!r} is not one of {[None, *self]}")
        return super().__contains__(value)


class BerryPickEnv(gym.Env, EzPickle):
    """Pick the target berry of a scene; see the module docstring for spaces and reward."""

    metadata = {"render_modes": _RenderModes(["human", "rgb_array"]), "render_fps": 20}

    def __init__(
        self,
        render_mode: str | None = None,
        obs_mode: str = "default",
        reward_type: str = "dense",
        scene: str = "pick_dense",
        geometry: GripperGeometry | dict | None = None,
        alignment_weight: float = RewardWeights.alignment_weight,
        swallow_weight: float = RewardWeights.swallow_weight,
        neighbour_weight: float = RewardWeights.neighbour_weight,
        damage_weight: float = RewardWeights.damage_weight,
        time_weight: float = RewardWeights.time_weight,
        success_weight: float = RewardWeights.success_weight,
        failure_weight: float = RewardWeights.failure_weight,
        **overrides: Any,
    ) -> None:
        EzPickle.__init__(
            self, render_mode=render_mode, obs_mode=obs_mode, reward_type=reward_type, scene=scene,
            geometry=geometry, alignment_weight=alignment_weight, swallow_weight=swallow_weight,
            neighbour_weight=neighbour_weight, damage_weight=damage_weight, time_weight=time_weight,
            success_weight=success_weight, failure_weight=failure_weight, **overrides,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:  # a non-string raises there
            raise ValueError(f"render_mode={render_mode!r} is not one of {[None, *self.metadata['render_modes']]}")
        if not (isinstance(obs_mode, str) and obs_mode in OBS_MODES):
            raise ValueError(f"obs_mode={obs_mode!r} is not one of {list(OBS_MODES)}")
        if not (isinstance(reward_type, str) and reward_type in REWARD_TYPES):
            raise ValueError(f"reward_type={reward_type!r} is not one of {list(REWARD_TYPES)}")
        scene_over = {k: v for k, v in overrides.items() if k in cfgmod.SCENE_SCHEMA}
        sensor_over = {k: v for k, v in overrides.items() if k in cfgmod.SENSOR_SCHEMA}
        unknown = sorted(set(overrides) - set(scene_over) - set(sensor_over), key=repr)
        if unknown:
            valid = sorted(_CONSTRUCTOR_KWARGS) + sorted(cfgmod.SCENE_SCHEMA) + sorted(cfgmod.SENSOR_SCHEMA)
            raise ValueError(f"unknown keyword argument(s) {unknown} for {type(self).__name__}; valid: {valid}")
        self.scene_config = cfgmod.merged(cfgmod.load_scene(scene), scene_over, cfgmod.SCENE_SCHEMA, "gym.make kwargs")
        sensor_cfg = cfgmod.merged(cfgmod.load_sensor(), sensor_over, cfgmod.SENSOR_SCHEMA, "gym.make kwargs")
        geometry = resolve_geometry(geometry)
        self.geometry = geometry
        self.weights = RewardWeights(
            alignment_weight, swallow_weight, neighbour_weight, damage_weight, time_weight, success_weight,
            failure_weight,
        )
        self.render_mode = render_mode
        self.obs_mode = obs_mode
        self.sparse = reward_type == "sparse"
        ir_fields = {k: sensor_cfg[k] for k in ("read_noise", "full_sun_ambient", "signal_at_peak",
                                                 "falloff_exponent", "adc_full_scale")}
        self.ir_spec = IRSensorSpec(**ir_fields)
        self.sim_spec = SimSpec()
        self.mount_spec = MountSpec()
        self.world = BerryWorld(
            geometry, self.sim_spec, ServoSpec(), self.mount_spec, MaterialSpec(), self.ir_spec,
            led_filter=sensor_cfg["led_filter"], calibration=sensor_cfg["calibration"],
            gui=render_mode == "human", visual=render_mode is not None or obs_mode == "depth",
        )
        self.dt = self.sim_spec.control_period
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.dt}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
        low = np.array([-1, -1, -1, self.geometry.min_servo_angle / self.geometry.max_servo_angle,
                        -1, -1, -1, 0, -1, -1, -1, 0, 0], dtype=np.float32)
        high = np.ones(DEFAULT_OBS_SIZE, dtype=np.float32)
        state_space = spaces.Box(low, high, dtype=np.float32)
        # the default observation's bounds, as float64 for the clip in every step
        self._state_low, self._state_high = low.astype(np.float64), high.astype(np.float64)
        if obs_mode == "privileged":
            self.observation_space = spaces.Box(
                np.concatenate([low, -np.ones(PRIVILEGED_EXTRA, np.float32)]),
                np.concatenate([high, np.ones(PRIVILEGED_EXTRA, np.float32)]), dtype=np.float32,
            )
        elif obs_mode == "depth":
            self.observation_space = spaces.Dict({
                "state": state_space,
                "depth": spaces.Box(0, 255, shape=(1, DEPTH_SIZE, DEPTH_SIZE), dtype=np.uint8),
            })
        else:
            self.observation_space = state_space
        self._episode_over = True
        self._closed = False

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # options first: a rejected reset leaves the env (its RNG and the episode under way) as it was
        episode_cfg = cfgmod.merged(self.scene_config, options, cfgmod.SCENE_SCHEMA, "reset(options=...)")
        super().reset(seed=seed)
        scene = sample_scene(episode_cfg, self.np_random)
        self.detection = self.world.reset(scene, self.np_random, capacity=scene_capacity(episode_cfg))
        self._cut_done = False
        self._episode_over = False
        self._last_damaged = 0
        self._ir_counts, self._ir_dist, _ = self.world.ir_sample(self.np_random)
        return self._observation(), self._info(dict.fromkeys(REWARD_TERMS, 0.0), outcome(self.world))

    def step(self, action):
        if self._episode_over:
            raise RuntimeError("the episode has ended (or reset() was never called): call reset() before step()")
        a = self._validate_action(action)
        w = self.world
        if a[4] > CUT_THRESHOLD:
            self._run_cut_sequence()
            self._cut_done = True
        else:
            w.gripper.command(a[:3] * self.mount_spec.search_speed, (a[3] + 1.0) / 2.0 * self.geometry.max_servo_angle)
            w.step(1)
        self._ir_counts, self._ir_dist, _ = w.ir_sample(self.np_random)
        result = outcome(w)
        damaged_now = len(result["damaged"])
        newly = damaged_now - self._last_damaged
        self._last_damaged = damaged_now
        terminated = self._cut_done
        reward, terms = step_reward(w, self.weights, self.sparse, newly, terminated, result)
        self._episode_over = terminated
        return self._observation(), reward, terminated, False, self._info(terms, result)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        c = self.world.image_client()
        focus = self.detection.shoulder_centre - np.array([0.0, 0.0, 0.03])
        view = c.computeViewMatrix((focus + np.array([0.22, -0.30, -0.02])).tolist(), focus.tolist(), [0, 0, 1])
        proj = c.computeProjectionMatrixFOV(50.0, RENDER_WIDTH / RENDER_HEIGHT, 0.02, 3.0)
        img = c.getCameraImage(RENDER_WIDTH, RENDER_HEIGHT, view, proj, renderer=c.ER_TINY_RENDERER,
                               lightDirection=[0.4, -0.6, 1.0], shadow=0)
        rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (RENDER_HEIGHT, RENDER_WIDTH, 4))
        return rgba[:, :, :3].copy()

    def close(self):
        if not self._closed:
            self.world.close()
            self._closed = True
        super().close()

    # -------------------------------------------------------------- internals
    def _validate_action(self, action) -> np.ndarray:
        """The action as a float64 copy clipped to the box; ValueError, naming the value, for
        another shape, NaN or Inf, or entries that are not real numbers.  Changes nothing."""
        if type(action) is np.ndarray and action.dtype.kind in "fiu":  # the hot path: ~3 us in all
            a = action
        else:
            a = self._coerce_action(action)
        shape = self.action_space.shape
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape}, got shape {a.shape}: {_short(action)}")
        a = a.astype(np.float64)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            values = ", ".join(f"action[{i}] = {a[i]}" for i in bad)
            raise ValueError(f"action must be finite: NaN or Inf at index {bad} ({values}), got {_short(action)}")
        return a.clip(-1.0, 1.0)

    def _coerce_action(self, action) -> np.ndarray:
        """Anything but a plain numeric ndarray as a numeric ndarray, or a ValueError naming it."""
        want = f"{self.action_space.shape[0]} real numbers (an array of floats or ints)"
        if action is None or isinstance(action, (str, bytes, bytearray, Mapping, set, frozenset)):
            raise ValueError(f"action must be {want}, got {type(action).__name__} {_short(action)}")
        if isinstance(action, np.ma.MaskedArray) and np.ma.is_masked(action):
            raise ValueError(f"action must be {want}, got a masked array with masked entries: {_short(action)}")
        try:
            a = np.asarray(action)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"action must be {want}, got {_short(action)} ({exc})") from exc
        kind = a.dtype.kind
        if kind == "O":  # e.g. a list holding None, or Python ints too large for int64
            values = []
            for i, v in enumerate(a.ravel().tolist()):
                if not _is_real(v):
                    raise ValueError(f"action must be {want}, got {_short(v, 80)} at (flat) index {i} of {_short(action)}")
                try:
                    values.append(float(v))
                except OverflowError as exc:
                    raise ValueError(
                        f"action must be finite, got a number too large for a float at (flat) index {i}: {_short(v, 80)}"
                    ) from exc
            a = np.array(values, dtype=np.float64).reshape(a.shape)
        elif kind == "b":
            raise ValueError(f"action must be {want}, got booleans: {_short(action)}")
        elif kind not in "fiu":
            raise ValueError(f"action must be {want}, got dtype {a.dtype}: {_short(action)}")
        elif isinstance(action, (list, tuple)) and any(isinstance(v, (bool, np.bool_)) for v in action):
            raise ValueError(f"action must be {want}, got a bool in {_short(action)}")
        return a

    def _run_cut_sequence(self) -> None:
        """Close the fingers, cut, open the blades, let the berry drop (all inside this step)."""
        w, g, dt = self.world, self.geometry, self.sim_spec.control_period
        speed = w.gripper.servo_spec.max_speed
        w.gripper.command(np.zeros(3), 0.0)
        w.step(int(math.ceil(max(w.servo_angle, 0.0) / speed / dt)) + int(FINGER_SETTLE_TIME / dt))
        w.gripper.command(np.zeros(3), g.min_servo_angle)
        w.step(int(math.ceil((w.servo_angle - g.min_servo_angle) / speed / dt)))
        w.cut()
        w.gripper.command(np.zeros(3), 0.0)
        w.step(int(math.ceil(-g.min_servo_angle / speed / dt)))
        w.step(int(SETTLE_TIME / dt))

    def _observation(self):
        w, g = self.world, self.geometry
        pos = w.mount_position()
        state = np.empty(DEFAULT_OBS_SIZE, dtype=np.float64)
        state[0:3] = self._ir_counts / self.ir_spec.adc_full_scale
        state[3] = w.servo_angle / g.max_servo_angle
        state[4:7] = (pos - self.detection.shoulder_centre) / DISPLACEMENT_SCALE
        state[7] = self.detection.shoulder_diameter / DIAMETER_SCALE
        state[8:11] = w.gripper.velocity / self.mount_spec.search_speed
        state[11] = 1.0 if self._cut_done else 0.0
        state[12] = w.sim_time / TIME_LIMIT_S
        # np.minimum(np.maximum(...)) is np.clip to the bit, at half its cost on 13 numbers
        state = np.minimum(np.maximum(state, self._state_low), self._state_high).astype(np.float32)
        if self.obs_mode == "privileged":
            return np.concatenate([state, self._privileged()]).astype(np.float32)
        if self.obs_mode == "depth":
            return {"state": state, "depth": self._depth_image()}
        return state

    def _privileged(self) -> np.ndarray:
        w = self.world
        pos = w.mount_position()
        extra = np.zeros(PRIVILEGED_EXTRA)
        extra[0:3] = (w.fruit_shoulder_centre(0) - pos) / DISPLACEMENT_SCALE
        extra[3] = w.berries[0].spec.shoulder_diameter / DIAMETER_SCALE
        extra[4:7] = np.where(np.isfinite(self._ir_dist), self._ir_dist / BEAM_SCALE, 1.0)
        rel = w.fruit_states()[2] - pos
        nearest = 1 + np.argsort(pm.norm(rel[1:]), kind="stable")[:3]
        for k, i in enumerate(nearest):
            extra[7 + 3 * k : 10 + 3 * k] = rel[i] / DISPLACEMENT_SCALE
        ring = inside_ring_all(w)
        extra[16] = 1.0 if w.berries[0].attached else 0.0
        extra[17] = 1.0 if ring[0] else 0.0
        extra[18] = 1.0 if w.state.damaged[0] else 0.0
        extra[19] = ring[1:].sum() / 10.0
        return np.clip(extra, -1.0, 1.0).astype(np.float32)

    def _depth_image(self) -> np.ndarray:
        w, g = self.world, self.geometry
        c = w.image_client()
        eye = w.mount_position() + np.array([0.0, 0.0, -g.container_height + 0.01])
        view = c.computeViewMatrix(eye.tolist(), (eye + np.array([0.0, 0.0, 1.0])).tolist(), [0, 1, 0])
        near = 0.01
        proj = c.computeProjectionMatrixFOV(60.0, 1.0, near, DEPTH_FAR)
        img = c.getCameraImage(DEPTH_SIZE, DEPTH_SIZE, view, proj, renderer=c.ER_TINY_RENDERER)
        buf = np.reshape(np.asarray(img[3], dtype=np.float64), (DEPTH_SIZE, DEPTH_SIZE))
        depth = DEPTH_FAR * near / (DEPTH_FAR - (DEPTH_FAR - near) * buf)
        return np.rint(np.clip(depth / DEPTH_FAR, 0.0, 1.0) * 255.0).astype(np.uint8)[None]

    def _info(self, terms: dict, result: dict) -> dict:
        info = dict(result)
        info["sim_time_s"] = float(self.world.sim_time)
        info["detection_occlusion"] = float(self.detection.occlusion)
        for k, v in terms.items():
            info[f"reward_{k}"] = float(v)
        return info
