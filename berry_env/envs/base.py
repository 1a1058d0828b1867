"""What every berry_env env shares: configuration, reset, step, render and input checks.

``BerryEnv`` joins three parts, each with one job: a ``BerryWorld`` (the Bullet bodies and the
gripper's mechanism, ``berry_env.sim.world``), the IR sensors (``berry_env.perception.ir_array``)
and a task (``berry_env.tasks``: what the episode asks, its rules, reward and success).  A
subclass names its task class, its default scene and its observation modes; reset and step are
the same for all:

* ``reset``: check the options, seed ``np_random``, draw the scene, ``world.reset``, the task's
  ``reset`` (detections, the gripper's start, the sunlight), the camera streams' start
  (``obs_mode="camera"``: the platform camera's, on a child generator of ``np_random``;
  ``"cameras"``: the container camera's too, on a second child), one IR sample;
* ``step``: check the action, the task's ``act``, one IR sample, the camera streams' images,
  the task's ``evaluate``.

The observation is the parts its mode lists (``OBSERVATION_MODES``), in ``berry_env.observation``'s
layout, relative to the task's current detection, with the task's extra values appended.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from berry_env import config as cfgmod
from berry_env import portable_math as pm
from berry_env import observation as obsmod
from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry
from berry_env.gripper.kinematics import cable_length
from berry_env.perception.camera_model import CameraErrors, CameraModelSpec
from berry_env.perception.camera_stream import (CameraStream, CameraStreamSpec, ContainerCameraStream,
                                                container_camera_position)
from berry_env.perception.ir_array import IRSensorArray
from berry_env.perception.ir_sensor import IRSensorSpec
from berry_env.sim.scene import sample_scene, scene_capacity
from berry_env.sim.specs import MaterialSpec, MountSpec, ServoSpec, SimSpec
from berry_env.sim.world import BerryWorld
from berry_env.tasks.pick import RewardWeights, inside_ring_all

REWARD_TYPES = ("dense", "sparse")
DEPTH_FAR = 0.30
"""[m] the depth image's far plane (255 = this far or farther)."""
DEPTH_SIZE = 48
"""[px] side of the depth image (SB3's default CnnPolicy needs at least 36 x 36)."""
RENDER_WIDTH, RENDER_HEIGHT = 320, 240
"""[px] size of ``render()``'s RGB image."""


@dataclasses.dataclass(frozen=True)
class ObservationPart:
    """One part of an env's observation: ``space(env)`` gives its space, ``value(env)`` its value
    now.  A flat part's value is a float32 vector, joined to the other flat parts of its mode in
    the order the mode lists them; an ``image`` part's value is an image of its own, under
    ``name`` in a Dict observation."""

    name: str
    space: Callable[[BerryEnv], spaces.Box]
    value: Callable[[BerryEnv], np.ndarray]
    image: bool = False


STATE_PART = ObservationPart(
    "state", lambda env: spaces.Box(*obsmod.state_bounds(env.geometry), dtype=np.float32), lambda env: env._state(),
)
"""The device's base vector, 13 values, only what the real gripper and camera give
(``obsmod.STATE``): IR counts / ADC full scale, servo angle / phi_max, gripper origin - detected
shoulder centre / 0.35 m, detected diameter / 60 mm, mount velocity / search speed, cut done (0/1)
and elapsed time / time limit, clipped to their bounds."""
PRIVILEGED_PART = ObservationPart(
    "privileged",
    lambda env: spaces.Box(-np.ones(obsmod.PRIVILEGED.size, np.float32), np.ones(obsmod.PRIVILEGED.size, np.float32),
                           dtype=np.float32),
    lambda env: env._privileged(),
)
"""The simulator's state, 20 values clipped to [-1, 1] (``obsmod.PRIVILEGED``): the target's
offset / 0.35 m and diameter / 60 mm, the beam distances / 60 mm, the 3 nearest other berries'
offsets / 0.35 m, the target's hanging, in-ring and damaged flags (0/1), other berries in the ring / 10."""
DEPTH_PART = ObservationPart(
    "depth", lambda env: spaces.Box(0, 255, shape=(1, DEPTH_SIZE, DEPTH_SIZE), dtype=np.uint8),
    lambda env: env._depth_image(), image=True,
)
"""The container camera's depth image, looking up through the fingers: uint8, 1 x 48 x 48,
0-255 for 0 to ``DEPTH_FAR`` (0.3 m)."""
CAMERA_PART = ObservationPart(
    "camera", lambda env: spaces.Box(obsmod.CAMERA.low, obsmod.CAMERA.high, dtype=np.float32),
    lambda env: env._stream_values(env.camera_stream).astype(np.float32),
)
"""The platform camera's detection stream, 6 values (``obsmod.CAMERA``): gripper origin - the
latest detected shoulder centre / 0.35 m, its diameter / 60 mm, its hidden fraction, its age / 1 s."""
CONTAINER_CAMERA_PART = ObservationPart(
    "container_camera",
    lambda env: spaces.Box(obsmod.CONTAINER_CAMERA.low, obsmod.CONTAINER_CAMERA.high, dtype=np.float32),
    lambda env: env._stream_values(env.container_stream).astype(np.float32),
)
"""The container camera's detection stream, 6 values as ``CAMERA_PART``'s (``obsmod.CONTAINER_CAMERA``)."""
TASK_PART = ObservationPart(
    "task", lambda env: spaces.Box(env.task.extra_layout.low, env.task.extra_layout.high, dtype=np.float32),
    lambda env: np.asarray(env.task.extra_observation(env.world), dtype=np.float32),
)
"""The task's extra values (its ``extra_layout``, e.g. ``obsmod.HARVEST``), appended to every
mode's flat parts where the task has them."""

OBSERVATION_MODES: dict[str, tuple[ObservationPart, ...]] = {
    "default": (STATE_PART,),
    "privileged": (STATE_PART, PRIVILEGED_PART),
    "depth": (STATE_PART, DEPTH_PART),
    "camera": (STATE_PART, CAMERA_PART),
    "cameras": (STATE_PART, CAMERA_PART, CONTAINER_CAMERA_PART),
}
"""Each ``obs_mode``'s parts.  Flat parts only: a ``Box``, their values joined; with an image: a
``Dict`` of the flat parts' joined values under ``"state"`` and each image under its name."""
OBS_MODES = tuple(OBSERVATION_MODES)
"""The observation modes' names, in ``OBSERVATION_MODES``' order (the Pick envs take them all)."""

EPISODE_SENSOR_KEYS = (
    "camera_rate_hz", "camera_latency_s", "camera_correlation_time_s", "camera_max_hidden", "camera_model",
    "camera_hand_eye_sigma_mm", "container_camera_offset_sigma_mm", "camera_miss_rate",
    "camera_false_positive_rate", "camera_gate_mm", "camera_track_gain", "camera_gate_growth_mm_s",
    "camera_gate_max_mm", "camera_track_reset_s", "camera_reacquire_mm", "camera_score_sigma", "arm_sigma_mm",
    "camera_neighbour_candidates", "camera_reidentification", "camera_appearance_sigma", "camera_appearance_gate_mm",
)
"""The sensor keys ``reset(options=...)`` takes beside the scene's, for that episode alone (the
cameras' model and streams; domain randomisation draws them per episode).  The IR sensors' keys
are ``gym.make`` kwargs only."""


def physics_specs(physics: dict) -> tuple[MountSpec, ServoSpec, MaterialSpec]:
    """The mount, servo and material specs: their defaults with the validated ``physics`` kwargs
    (``berry_env.config.PHYSICS_SCHEMA``, in their units) on top."""
    mount, servo, materials = MountSpec(), ServoSpec(), MaterialSpec()
    if "mount_acceleration_m_s2" in physics:
        mount = dataclasses.replace(mount, max_acceleration=physics["mount_acceleration_m_s2"])
    if "servo_speed_deg_s" in physics:
        servo = dataclasses.replace(servo, max_speed=math.radians(physics["servo_speed_deg_s"]))
    names = {"berry_density_kg_m3": "berry_density", "berry_friction": "friction",
             "stem_holding_force_n": "stem_holding_force", "stem_damping_per_s": "stem_damping"}
    changes = {field: physics[key] for key, field in names.items() if key in physics}
    if changes:
        materials = dataclasses.replace(materials, **changes)
    return mount, servo, materials


def _split_reset_options(options) -> tuple:
    """``reset``'s options as (scene options, camera options); anything but a mapping goes to the
    scene part, whose check names it; a key of neither is a ValueError naming it and the valid ones."""
    if not isinstance(options, Mapping):
        return options, None
    unknown = sorted((k for k in options if k not in cfgmod.SCENE_SCHEMA and k not in EPISODE_SENSOR_KEYS), key=repr)
    if unknown:
        raise ValueError(f"reset(options=...): unknown key(s) {unknown}; valid keys: "
                         f"{sorted(cfgmod.SCENE_SCHEMA) + sorted(EPISODE_SENSOR_KEYS)}")
    camera = {k: v for k, v in options.items() if k in EPISODE_SENSOR_KEYS}
    return {k: v for k, v in options.items() if k not in EPISODE_SENSOR_KEYS}, (camera or None)


_CONSTRUCTOR_KWARGS = (
    "render_mode", "obs_mode", "reward_type", "scene", "geometry",
    *(f for f in RewardWeights.__dataclass_fields__),
)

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


class BerryEnv(gym.Env, EzPickle):
    """A berry_env env: a task on a ``BerryWorld`` (see the module docstring).  Subclasses set
    ``task_class``, ``default_scene`` and ``obs_modes``."""

    metadata = {"render_modes": _RenderModes(["human", "rgb_array"]), "render_fps": 20}
    task_class: type
    default_scene: str
    obs_modes: tuple[str, ...] = ("default",)

    def __init__(
        self,
        render_mode: str | None = None,
        obs_mode: str = "default",
        reward_type: str = "dense",
        scene: str = "",
        geometry: GripperGeometry | dict | None = None,
        alignment_weight: float = RewardWeights.alignment_weight,
        swallow_weight: float = RewardWeights.swallow_weight,
        neighbour_weight: float = RewardWeights.neighbour_weight,
        damage_weight: float = RewardWeights.damage_weight,
        time_weight: float = RewardWeights.time_weight,
        success_weight: float = RewardWeights.success_weight,
        failure_weight: float = RewardWeights.failure_weight,
        stem_weight: float = RewardWeights.stem_weight,
        **overrides: Any,
    ) -> None:
        if isinstance(scene, str) and scene == "":  # not given: the env's own scene
            scene = self.default_scene
        EzPickle.__init__(
            self, render_mode=render_mode, obs_mode=obs_mode, reward_type=reward_type, scene=scene,
            geometry=geometry, alignment_weight=alignment_weight, swallow_weight=swallow_weight,
            neighbour_weight=neighbour_weight, damage_weight=damage_weight, time_weight=time_weight,
            success_weight=success_weight, failure_weight=failure_weight, stem_weight=stem_weight, **overrides,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:  # a non-string raises there
            raise ValueError(f"render_mode={render_mode!r} is not one of {[None, *self.metadata['render_modes']]}")
        if not (isinstance(obs_mode, str) and obs_mode in self.obs_modes):
            raise ValueError(f"obs_mode={obs_mode!r} is not one of {list(self.obs_modes)} for {type(self).__name__}")
        if not (isinstance(reward_type, str) and reward_type in REWARD_TYPES):
            raise ValueError(f"reward_type={reward_type!r} is not one of {list(REWARD_TYPES)}")
        parts = OBSERVATION_MODES[obs_mode]
        scene_over = {k: v for k, v in overrides.items() if k in cfgmod.SCENE_SCHEMA}
        sensor_over = {k: v for k, v in overrides.items() if k in cfgmod.SENSOR_SCHEMA}
        physics_over = {k: v for k, v in overrides.items() if k in cfgmod.PHYSICS_SCHEMA}
        unknown = sorted(set(overrides) - set(scene_over) - set(sensor_over) - set(physics_over), key=repr)
        if unknown:
            valid = (sorted(_CONSTRUCTOR_KWARGS) + sorted(cfgmod.SCENE_SCHEMA) + sorted(cfgmod.SENSOR_SCHEMA)
                     + sorted(cfgmod.PHYSICS_SCHEMA))
            raise ValueError(f"unknown keyword argument(s) {unknown} for {type(self).__name__}; valid: {valid}")
        self.scene_config = cfgmod.merged(cfgmod.load_scene(scene), scene_over, cfgmod.SCENE_SCHEMA, "gym.make kwargs")
        sensor_cfg = cfgmod.merged(cfgmod.load_sensor(), sensor_over, cfgmod.SENSOR_SCHEMA, "gym.make kwargs")
        geometry = resolve_geometry(geometry)
        self.geometry = geometry
        self.weights = RewardWeights(
            alignment_weight, swallow_weight, neighbour_weight, damage_weight, time_weight, success_weight,
            failure_weight, stem_weight,
        )
        self.render_mode = render_mode
        self.obs_mode = obs_mode
        self.sparse = reward_type == "sparse"
        ir_fields = {k: sensor_cfg[k] for k in ("read_noise", "full_sun_ambient", "signal_at_peak",
                                                 "falloff_exponent", "adc_full_scale")}
        self.ir_spec = IRSensorSpec(**ir_fields)
        self.sim_spec = SimSpec()
        physics = cfgmod.validate(physics_over, cfgmod.PHYSICS_SCHEMA, "gym.make kwargs", complete=False)
        self.mount_spec, servo_spec, materials = physics_specs(physics)
        self.world = BerryWorld(
            geometry, self.sim_spec, servo_spec, self.mount_spec, materials,
            gui=render_mode == "human", visual=render_mode is not None or any(p.image for p in parts),
        )
        self.ir_sensors = IRSensorArray(self.ir_spec, led_filter=sensor_cfg["led_filter"],
                                        calibration=sensor_cfg["calibration"])
        self.task = self.task_class(self.weights, self.sparse)
        self.dt = self.sim_spec.control_period
        self.sensor_config = sensor_cfg
        """The sensor config this env was made with (``configs/sensors.yaml`` and the sensor kwargs)."""
        self._camera_parts = (CAMERA_PART in parts, CONTAINER_CAMERA_PART in parts)
        self.camera_errors: CameraErrors | None = None
        """The episode's draws of the realistic camera model, None under the ideal one."""
        self._make_cameras(sensor_cfg)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.dt}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.task.action_size,), dtype=np.float32)
        low, high = obsmod.state_bounds(geometry)
        # the default observation's bounds, as float64 for the clip in every step
        self._state_low, self._state_high = low.astype(np.float64), high.astype(np.float64)
        if self.task.extra_layout is not None:
            parts += (TASK_PART,)
        self._flat_parts = tuple(p for p in parts if not p.image)
        self._image_parts = tuple(p for p in parts if p.image)
        flat = [p.space(self) for p in self._flat_parts]
        box = flat[0] if len(flat) == 1 else spaces.Box(
            np.concatenate([b.low for b in flat]), np.concatenate([b.high for b in flat]), dtype=np.float32)
        self.observation_space = box if not self._image_parts else spaces.Dict(
            {"state": box, **{p.name: p.space(self) for p in self._image_parts}})
        self._state_buffer = np.empty(obsmod.STATE.size, dtype=np.float64)
        self._episode_over = True
        self._closed = False

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # options first: a rejected reset leaves the env (its RNG and the episode under way) as it was
        scene_options, camera_options = _split_reset_options(options)
        episode_cfg = cfgmod.merged(self.scene_config, scene_options, cfgmod.SCENE_SCHEMA, "reset(options=...)")
        cameras_cfg = cfgmod.merged(self.sensor_config, camera_options, cfgmod.SENSOR_SCHEMA, "reset(options=...)")
        if {k: cameras_cfg[k] for k in EPISODE_SENSOR_KEYS} != self._cameras_config:
            self._make_cameras(cameras_cfg)  # checks everything before it changes anything
        super().reset(seed=seed)
        scene = sample_scene(episode_cfg, self.np_random)
        self.world.reset(scene, punnet=self.task.punnet, capacity=scene_capacity(episode_cfg))
        errors = None
        if self.camera_model.realistic:  # a child generator of its own, spawned before the streams'
            errors = CameraErrors.draw(self.camera_model, len(self.world.berries), self.np_random.spawn(1)[0])
        self.camera_errors = errors
        self.task.reset(self.world, self.ir_sensors, self.np_random, errors)
        if self.camera_stream is not None:  # child generators: np_random's own draws stay those of the default mode
            children = self.np_random.spawn(1 if self.container_stream is None else 2)  # the first: "camera"'s
            self.camera_stream.reset(self.world, scene, self.task.detection, children[0], errors)
            if self.container_stream is not None:
                self.container_stream.reset(self.world, scene, self.task.detection, children[1], errors)
        self._episode_over = False
        self._sample_ir()
        return self.observation(), self.task.reset_info(self.world)

    def step(self, action):
        if self._episode_over:
            raise RuntimeError("the episode has ended (or reset() was never called): call reset() before step()")
        a = self._validate_action(action)
        self.task.act(self.world, a)
        self._sample_ir()
        if self.camera_stream is not None:
            self.camera_stream.step(self.world)
        if self.container_stream is not None:
            self.container_stream.step(self.world)
        reward, terminated, info = self.task.evaluate(self.world)
        self._episode_over = terminated
        return self.observation(), float(reward), bool(terminated), False, info

    def reported_mount_position(self) -> np.ndarray:
        """[m] the gripper origin as the arm reports it: its true position plus the episode's arm
        offset under the realistic camera model, the true position under the ideal one."""
        position = self.world.mount_position()
        return position if self.camera_errors is None else position + self.camera_errors.arm_offset

    @property
    def arm_offset(self) -> np.ndarray:
        """[m] the arm's reported position minus its true one this episode (zeros under the ideal
        camera model)."""
        return np.zeros(3) if self.camera_errors is None else self.camera_errors.arm_offset.copy()

    @property
    def detection(self):
        """The camera's detection the observation is relative to now (the task's)."""
        return self.task.detection

    def observation(self):
        """The observation of the episode now (what ``reset`` and ``step`` return): the parts of
        its mode (``OBSERVATION_MODES``)."""
        flat = [p.value(self) for p in self._flat_parts]
        vector = flat[0] if len(flat) == 1 else np.concatenate(flat)
        if not self._image_parts:
            return vector
        return {"state": vector, **{p.name: p.value(self) for p in self._image_parts}}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        c = self.world.image_client()
        focus = self.task.detection.shoulder_centre - np.array([0.0, 0.0, 0.03])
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
    def _make_cameras(self, sensor_cfg: dict) -> None:
        """The camera model and detection streams of ``sensor_cfg`` (a complete sensor config):
        ``camera_model``, ``camera_stream`` and ``container_stream``."""
        mm = 1e-3
        stream_spec = CameraStreamSpec(
            rate_hz=sensor_cfg["camera_rate_hz"], latency_s=sensor_cfg["camera_latency_s"],
            correlation_time_s=sensor_cfg["camera_correlation_time_s"], max_hidden=sensor_cfg["camera_max_hidden"],
        )
        model = CameraModelSpec(
            name=sensor_cfg["camera_model"], hand_eye_sigma=sensor_cfg["camera_hand_eye_sigma_mm"] * mm,
            container_offset_sigma=sensor_cfg["container_camera_offset_sigma_mm"] * mm,
            miss_rate=sensor_cfg["camera_miss_rate"], false_positive_rate=sensor_cfg["camera_false_positive_rate"],
            gate=sensor_cfg["camera_gate_mm"] * mm, track_gain=sensor_cfg["camera_track_gain"],
            gate_growth=sensor_cfg["camera_gate_growth_mm_s"] * mm, gate_max=sensor_cfg["camera_gate_max_mm"] * mm,
            track_reset=sensor_cfg["camera_track_reset_s"], reacquire=sensor_cfg["camera_reacquire_mm"] * mm,
            score_sigma=sensor_cfg["camera_score_sigma"],
            arm_sigma=sensor_cfg["arm_sigma_mm"] * mm, neighbour_candidates=sensor_cfg["camera_neighbour_candidates"],
            reidentification=sensor_cfg["camera_reidentification"],
            appearance_sigma=sensor_cfg["camera_appearance_sigma"],
            appearance_gate=sensor_cfg["camera_appearance_gate_mm"] * mm,
        )
        platform, container = self._camera_parts
        camera_stream = CameraStream(stream_spec, self.dt) if platform else None
        container_stream = ContainerCameraStream(stream_spec, self.dt) if container else None
        self.camera_model = model
        """The cameras' error model (``berry_env.perception.camera_model``)."""
        self.camera_stream = camera_stream
        """The platform camera's detection stream (``obs_mode="camera"`` and ``"cameras"``), else None."""
        self.container_stream = container_stream
        """The container camera's detection stream (``obs_mode="cameras"``), else None."""
        self._cameras_config = {k: sensor_cfg[k] for k in EPISODE_SENSOR_KEYS}

    def _sample_ir(self) -> None:
        self._ir_counts, self._ir_dist, _ = self.ir_sensors.sample(self.world, self.np_random)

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

    def _state(self) -> np.ndarray:
        """``STATE_PART``'s value now: the default observation, clipped to its bounds, float32."""
        w, task = self.world, self.task
        state = obsmod.encode_state(
            self._state_buffer, self._ir_counts, w.servo_angle, self.reported_mount_position() - task.detection.shoulder_centre,
            task.detection.shoulder_diameter, w.mount_velocity, task.cut_done, w.sim_time, task.time_limit_s,
            self.ir_spec, self.geometry, self.mount_spec,
        )
        # np.minimum(np.maximum(...)) is np.clip to the bit, at half its cost on 13 numbers
        return np.minimum(np.maximum(state, self._state_low), self._state_high).astype(np.float32)

    def _privileged(self) -> np.ndarray:
        """``PRIVILEGED_PART``'s value now, float32."""
        w = self.world
        pos = w.mount_position()
        rel = w.fruit_states()[2] - pos
        nearest = 1 + np.argsort(pm.norm(rel[1:]), kind="stable")[:3]
        ring = inside_ring_all(w)
        extra = obsmod.encode_privileged(
            np.zeros(obsmod.PRIVILEGED.size), w.fruit_shoulder_centre(0) - pos, w.berries[0].spec.shoulder_diameter,
            self._ir_dist, rel[nearest], w.berries[0].attached, ring[0], self.task.state.damaged[0], ring[1:].sum(),
        )
        return np.clip(extra, -1.0, 1.0).astype(np.float32)

    def _stream_values(self, stream) -> np.ndarray:
        """A detection stream's 6 observation values (``obsmod.encode_camera``); before its first
        detection: no offset, no size, all hidden, saturated age."""
        w, latest = self.world, stream.latest
        if latest is None:
            return obsmod.encode_camera(np.empty(obsmod.CAMERA.size), np.zeros(3), 0.0, 1.0, math.inf)
        return obsmod.encode_camera(np.empty(obsmod.CAMERA.size), self.reported_mount_position() - latest.shoulder_centre,
                                    latest.shoulder_diameter, latest.hidden, stream.age(w.sim_time))

    def _depth_image(self) -> np.ndarray:
        """``DEPTH_PART``'s value now: uint8, 1 x 48 x 48, 0-255 for 0 to ``DEPTH_FAR``."""
        w, g = self.world, self.geometry
        c = w.image_client()
        eye = container_camera_position(w.mount_position(), g)
        view = c.computeViewMatrix(eye.tolist(), (eye + np.array([0.0, 0.0, 1.0])).tolist(), [0, 1, 0])
        near = 0.01
        proj = c.computeProjectionMatrixFOV(60.0, 1.0, near, DEPTH_FAR)
        img = c.getCameraImage(DEPTH_SIZE, DEPTH_SIZE, view, proj, renderer=c.ER_TINY_RENDERER)
        buf = np.reshape(np.asarray(img[3], dtype=np.float64), (DEPTH_SIZE, DEPTH_SIZE))
        depth = DEPTH_FAR * near / (DEPTH_FAR - (DEPTH_FAR - near) * buf)
        return np.rint(np.clip(depth / DEPTH_FAR, 0.0, 1.0) * 255.0).astype(np.uint8)[None]


__all__ = ["BerryEnv", "DEPTH_FAR", "DEPTH_SIZE", "OBSERVATION_MODES", "OBS_MODES", "REWARD_TYPES", "ObservationPart",
           "resolve_geometry"]
