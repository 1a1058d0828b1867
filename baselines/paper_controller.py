"""The paper's controller as a policy: IR localisation, two PID loops and stem-length control.

Xiong, From & Isler (ICRA 2018), Sec. IV and Fig. 13: move below the detected
berry, open the fingers to its detected size (inverse kinematics, Eq. 1-4),
lift slowly while the IR sensors search, swallow, run two parallel PID loops
on error_x and error_y (Eq. 10) until under the threshold, move by offset_z for
the wanted stem length (Eq. 11-13), close the fingers and cut.

It reads only the default observation (what the device and its camera give:
IR counts, servo angle, displacement from the detection, detected diameter,
mount velocity), never privileged state.  IR counts become distances through
the device's calibration (``IRCalibration``, Fig. 5b), as on the real gripper.
With ``camera_stream=True`` it reads an ``obs_mode="camera"`` observation and re-targets its
approach on the platform camera's detection stream: while it moves below the berry and searches
upward, it centres on a fused estimate of the target's position instead of the first look: the
weighted mean of the detections so far, each weighted by (1 - its hidden fraction) ^
``camera_weight_power``, the older ones' weights cut by ``camera_forgetting`` at each new one
(the alignment, the stem move and the cut are the paper's, on the IR sensors and the first look).
With ``bottom_view=True`` as well it reads an ``obs_mode="cameras"`` observation and, while it
searches upward with the fingers open, centres on the container camera's latest detection (the
paper's bottom view, Fig. 11(b), looking up through the opened fingers) where it has one younger
than ``BOTTOM_VIEW_MAX_AGE_S``; with ``stem_d_max: bottom_view`` its stem move takes D_max from that
camera too (the policy ``baseline-cameras``).

It follows stable-baselines3's ``predict`` interface, so one evaluator runs it
exactly as it runs a trained agent; it is stateful per env (the phase), reset
by ``episode_start``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from baselines.oracle import BACKOFF_SPEED
from berry_env import portable_math as pm
from berry_env.config import config_dir, load_yaml, require_finite_numbers
from berry_env.observation import (CAMERA, CAMERA_AGE_SCALE, CONTAINER_CAMERA, STATE, decode_camera,
                                   decode_container_camera, decode_observation)
from berry_env.gripper.geometry import DEFAULT_GEOMETRY, GripperGeometry
from berry_env.gripper.kinematics import finger_angle, servo_angle_for_opening
from berry_env.perception.ir_sensor import IRCalibration, IRSensorSpec
from berry_env.perception.localisation import locate_section
from berry_env.perception.stem_length import section_height, stem_offset_z
from berry_env.sim.specs import MountSpec, SimSpec
from berry_env.units import mm

CONFIG_PATH = config_dir() / "baseline.yaml"
"""``configs/baseline.yaml`` (shipped inside the package as ``berry_env/configs/baseline.yaml``)."""


class Phase(enum.IntEnum):
    APPROACH = 0
    SEARCH = 1
    ALIGN = 2
    STEM = 3
    CUT = 4


@dataclass(frozen=True)
class ControllerConfig:
    """Gains, speeds and thresholds.  Their one home is ``configs/baseline.yaml`` (mm at this
    edge, SI inside); build it with ``ControllerConfig.load(**overrides)``."""

    opening_margin_mm: float
    centre_tolerance_mm: float
    search_speed_m_s: float
    swallow_fraction: float
    search_limit_mm: float
    kp_per_s: float
    ki_per_s2: float
    kd: float
    target_x_mm: float
    target_y_mm: float
    threshold_mm: float
    align_timeout_s: float
    stem_length_mm: float
    z_gain_per_s: float
    z_tolerance_mm: float
    camera_weight_power: float
    camera_forgetting: float
    back_off_when_lost_s: float
    """[s] while it approaches and searches on ``obs_mode="cameras"`` observations, the controller
    descends at half the mount's search speed whenever both camera streams' latest reports are
    older than this (their ``camera_age`` and ``container_age``), so that a berry the fingers
    pushed aside can swing back into view (the back-off of ``oracle-cameras``'s
    ``back_off_when_lost``); 0 (the default) never.  It needs ``bottom_view``."""
    stem_d_max: str
    """Where the stem move (Eq. 12-13) takes D_max from: ``first_look`` (the camera's detection the
    episode starts from, the paper's) or ``bottom_view`` (the container camera's latest detection,
    the paper's bottom view of Fig. 11(b), on ``obs_mode="cameras"`` observations; the first look
    where it has none younger than ``BOTTOM_VIEW_MAX_AGE_S``)."""

    @classmethod
    def load(cls, path: str | Path = CONFIG_PATH, **overrides) -> ControllerConfig:
        """Read the YAML, apply keyword overrides; unknown keys are an error naming them."""
        values = dict(load_yaml(Path(path)))
        values.update(overrides)
        valid = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - valid)
        if unknown:
            raise ValueError(f"unknown controller setting(s) {unknown}; valid: {sorted(valid)}")
        missing = sorted(valid - set(values))
        if missing:
            raise ValueError(f"{path}: missing controller setting(s) {missing}")
        choice = values.pop("stem_d_max")
        if choice not in STEM_D_MAX_SOURCES:
            raise ValueError(f"controller setting stem_d_max must be one of {list(STEM_D_MAX_SOURCES)}, got {choice!r}")
        require_finite_numbers(values, "controller setting")
        if not 0.0 <= values["back_off_when_lost_s"] < CAMERA_AGE_SCALE:
            raise ValueError(f"controller setting back_off_when_lost_s must be >= 0 s and below the observation's "
                             f"{CAMERA_AGE_SCALE} s age scale, got {values['back_off_when_lost_s']!r}")
        return cls(**values, stem_d_max=choice)


STEM_D_MAX_SOURCES = ("first_look", "bottom_view")
"""The values of ``ControllerConfig.stem_d_max``."""

BOTTOM_VIEW_MAX_AGE_S = 0.5
"""[s] the oldest container-camera detection the controller uses (its aim while searching, with
``bottom_view``; D_max for its stem move, with ``stem_d_max: bottom_view``).  Ours: five of the
camera's 10 Hz frames, in which the search lifts the gripper 15 mm (``search_speed_m_s``)."""


def recent_bottom_view(obs: np.ndarray) -> dict | None:
    """The container camera's report in ``obs`` (``decode_container_camera``) where it holds a
    detection younger than ``BOTTOM_VIEW_MAX_AGE_S``; None where it holds none, or none of late."""
    view = decode_container_camera(obs)
    return None if view["hidden"] >= 1.0 or view["age"] > BOTTOM_VIEW_MAX_AGE_S else view


def clip_d_max(diameter) -> float:
    """[m] a D_max reading ``diameter`` [m] as the controller takes it: clipped to 10-60 mm."""
    return float(np.clip(diameter, mm(10), mm(60)))


def detected_d_max(decoded: dict) -> float:
    """[m] D_max as the controller uses it: the observation's detected shoulder diameter
    (``decode_observation``'s ``detected_diameter``), ``clip_d_max``-ed."""
    return clip_d_max(decoded["detected_diameter"])


class PID:
    """One PID loop on a scalar error [m] giving a velocity [m/s], sampled every ``dt`` [s]."""

    def __init__(self, kp: float, ki: float, kd: float, dt: float, limit: float) -> None:
        self.kp, self.ki, self.kd, self.dt, self.limit = kp, ki, kd, dt, limit
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.previous: float | None = None

    def __call__(self, error: float) -> float:
        derivative = 0.0 if self.previous is None else (error - self.previous) / self.dt
        self.previous = error
        candidate = self.integral + error * self.dt
        out = self.kp * error + self.ki * candidate + self.kd * derivative
        if abs(out) <= self.limit:  # anti-windup: the integral only grows while not saturated
            self.integral = candidate
        return max(-self.limit, min(self.limit, out))


@dataclass
class _EnvState:
    phase: Phase = Phase.APPROACH
    time_in_phase: float = 0.0
    target_z: float = 0.0
    last_section: tuple | None = None
    aim_sum: np.ndarray | None = None  # [m] weighted sum of (detection - first look), camera stream
    aim_weight: float = 0.0
    last_age: float = -1.0  # [s] the camera detection's age at the previous step
    log: list = field(default_factory=list)


class PaperController:
    """The paper's picking controller with SB3's ``predict`` interface (default observations only)."""

    def __init__(
        self,
        config: ControllerConfig | None = None,
        geometry: GripperGeometry = DEFAULT_GEOMETRY,
        ir_spec: IRSensorSpec | None = None,
        calibration: IRCalibration | None = None,
        camera_stream: bool = False,
        bottom_view: bool = False,
    ) -> None:
        self.config = config or ControllerConfig.load()
        self.camera_stream = bool(camera_stream)
        self.bottom_view = bool(bottom_view)
        if self.bottom_view and not self.camera_stream:
            raise ValueError("PaperController(bottom_view=True) also needs camera_stream=True (obs_mode='cameras')")
        if self.config.back_off_when_lost_s and not self.bottom_view:
            raise ValueError("controller setting back_off_when_lost_s needs both cameras' reports "
                             "(PaperController(bottom_view=True), obs_mode='cameras')")
        self.geometry = geometry
        self.ir_spec = ir_spec or IRSensorSpec()
        self.calibration = calibration or IRCalibration.device(self.ir_spec)
        self.dt = SimSpec().control_period
        self.action_scale = MountSpec().search_speed
        self._states: list[_EnvState] = []
        self._pids: list[tuple[PID, PID]] = []

    # ------------------------------------------------------------------ SB3 API
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions for a single observation (13,) or a batch (n, 13); returns (actions, state)."""
        obs = np.asarray(observation, dtype=np.float64)
        if self.camera_stream and obs.shape[-1] < CAMERA.stop:
            raise ValueError(f"PaperController(camera_stream=True) needs obs_mode='camera' observations "
                             f"({CAMERA.stop} values), got shape {obs.shape}")
        if self.bottom_view and obs.shape[-1] < CONTAINER_CAMERA.stop:
            raise ValueError(f"PaperController(bottom_view=True) needs obs_mode='cameras' observations "
                             f"({CONTAINER_CAMERA.stop} values), got shape {obs.shape}")
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        n = batch.shape[0]
        while len(self._states) < n:
            self._states.append(_EnvState())
            self._pids.append(self._new_pids())
        if episode_start is not None:
            for i, start in enumerate(np.atleast_1d(episode_start)[:n]):
                if start:
                    self.reset(i)
        actions = np.stack([self._act(i, batch[i]) for i in range(n)]).astype(np.float32)
        return (actions[0] if single else actions), state

    def reset(self, index: int = 0) -> None:
        """Start a new episode for env ``index``."""
        while len(self._states) <= index:
            self._states.append(_EnvState())
            self._pids.append(self._new_pids())
        self._states[index] = _EnvState()
        for pid in self._pids[index]:
            pid.reset()

    def phase(self, index: int = 0) -> Phase:
        """The phase env ``index`` is in (APPROACH before its first step)."""
        return self._states[index].phase if index < len(self._states) else Phase.APPROACH

    # ---------------------------------------------------------------- control
    def _new_pids(self) -> tuple[PID, PID]:
        c = self.config
        return (PID(c.kp_per_s, c.ki_per_s2, c.kd, self.dt, self.action_scale),
                PID(c.kp_per_s, c.ki_per_s2, c.kd, self.dt, self.action_scale))

    def swallowed(self, observation) -> bool:
        """Whether the IR sensors see the target swallowed in one observation: a valid section
        estimate whose diameter is at least ``swallow_fraction`` of the detected D_max (the test
        that ends the search and starts the alignment, Sec. IV and Fig. 13)."""
        obs = np.asarray(observation, dtype=np.float64)
        est, _, _ = self.sense(obs)
        return self._is_swallowed(est, detected_d_max(decode_observation(obs, self.ir_spec, self.geometry)))

    def start_alignment(self, index: int = 0) -> None:
        """Start env ``index``'s episode afresh at the alignment (PID loops reset), so that its
        next ``predict`` runs the paper's alignment, stem move and cut from wherever another
        policy brought the gripper."""
        self.reset(index)
        self._enter(self._states[index], Phase.ALIGN)

    def _is_swallowed(self, est, d_max: float) -> bool:
        return bool(est.valid and est.diameter >= self.config.swallow_fraction * d_max)

    def sense(self, obs: np.ndarray):
        """(section estimate, beam distances [m], finger angle [rad]) from one observation."""
        g = self.geometry
        counts = obs[STATE["ir_counts"]] * self.ir_spec.adc_full_scale
        distances = np.asarray(self.calibration.distance(counts))
        phi = float(np.clip(obs[STATE["servo_angle"]][0] * g.max_servo_angle, g.min_servo_angle, g.max_servo_angle))
        theta = float(finger_angle(max(phi, 0.0), g))
        return locate_section(distances, theta, g), distances, theta

    def _act(self, i: int, obs: np.ndarray) -> np.ndarray:
        c, g, st = self.config, self.geometry, self._states[i]
        o = decode_observation(obs, self.ir_spec, g)
        disp = o["displacement"]
        # where to centre while approaching and searching: the first look, or the stream's fused estimate
        aim = self._fused_aim(st, obs, disp) if self.camera_stream else disp
        d_max = detected_d_max(o)
        opening = min(d_max / 2.0 + mm(c.opening_margin_mm), g.max_opening_radius)
        servo_target = float(servo_angle_for_opening(opening, g))
        servo_cmd = servo_target / g.max_servo_angle * 2.0 - 1.0
        v = np.zeros(3)
        cut = False
        st.time_in_phase += self.dt
        if st.phase in (Phase.APPROACH, Phase.SEARCH) and self._streams_lost(obs):
            v[2] = -BACKOFF_SPEED * self.action_scale  # the oracle's descent
        elif st.phase == Phase.APPROACH:
            v[:2] = np.clip(-aim[:2] * 4.0, -self.action_scale, self.action_scale)
            servo_ready = abs(o["servo_angle"] - servo_target) < math.radians(1.0)
            if servo_ready and pm.hypot(float(aim[0]), float(aim[1])) < mm(c.centre_tolerance_mm):
                self._enter(st, Phase.SEARCH)
        elif st.phase == Phase.SEARCH:
            if self.bottom_view:
                aim = self._bottom_view_aim(obs, aim)
            v[:2] = np.clip(-aim[:2] * 4.0, -self.action_scale, self.action_scale)
            v[2] = c.search_speed_m_s
            est, dist, theta = self.sense(obs)
            if self._is_swallowed(est, d_max):
                st.last_section = (est, float(dist[0]), theta)
                self._enter(st, Phase.ALIGN)
                v[:] = 0.0
            elif disp[2] > -mm(c.search_limit_mm):
                cut = True  # searched past the berry without swallowing it: give up
                self._enter(st, Phase.CUT)
        elif st.phase == Phase.ALIGN:
            est, dist, theta = self.sense(obs)
            if est.valid:
                st.last_section = (est, float(dist[0]), theta)
                ex = est.offset_x + mm(c.target_x_mm)  # Eq. 10
                ey = est.offset_y + mm(c.target_y_mm)
                pid_x, pid_y = self._pids[i]
                v[0], v[1] = pid_x(ex), pid_y(ey)
                if math.hypot(ex, ey) < mm(c.threshold_mm):
                    self._start_stem(st, disp, self.stem_d_max(obs, d_max))
            if st.phase == Phase.ALIGN and st.time_in_phase > c.align_timeout_s:
                self._start_stem(st, disp, self.stem_d_max(obs, d_max))
        elif st.phase == Phase.STEM:
            dz = st.target_z - disp[2]
            v[2] = float(np.clip(dz * c.z_gain_per_s, -self.action_scale, self.action_scale))
            if abs(dz) < mm(c.z_tolerance_mm) and pm.norm(o["mount_velocity"]) < 0.005:
                cut = True
                self._enter(st, Phase.CUT)
        else:
            cut = True
        action = np.zeros(5)
        action[:3] = np.clip(v / self.action_scale, -1.0, 1.0)
        action[3] = servo_cmd
        action[4] = 1.0 if cut else -1.0
        return action

    def _streams_lost(self, obs: np.ndarray) -> bool:
        """Whether both camera streams' latest reports are older than ``back_off_when_lost_s`` (never,
        where that is 0)."""
        wait = self.config.back_off_when_lost_s
        return bool(wait) and decode_camera(obs)["age"] > wait and decode_container_camera(obs)["age"] > wait

    def _fused_aim(self, st: _EnvState, obs: np.ndarray, disp: np.ndarray) -> np.ndarray:
        """[m] gripper origin minus the fused estimate of the target's shoulder centre: the first
        look moved by the weighted mean of the detections' offsets from it (taking in the
        observation's detection when it is new: its age fell)."""
        c = self.config
        cam = decode_camera(obs)
        if st.aim_sum is None or cam["age"] < st.last_age:
            offset = disp - cam["displacement"]  # [m] that detection's centre - the first look's
            weight = float(pm.power(max(1.0 - cam["hidden"], 0.0), c.camera_weight_power))
            if st.aim_sum is None:
                st.aim_sum = np.zeros(3)
            keep = 1.0 - c.camera_forgetting
            st.aim_sum = st.aim_sum * keep + weight * offset
            st.aim_weight = st.aim_weight * keep + weight
        st.last_age = cam["age"]
        if st.aim_weight <= 0.0:
            return disp
        return disp - st.aim_sum / st.aim_weight

    def _bottom_view_aim(self, obs: np.ndarray, aim: np.ndarray) -> np.ndarray:
        """[m] gripper origin minus the container camera's latest detected shoulder centre, where
        it has one younger than ``BOTTOM_VIEW_MAX_AGE_S``; else ``aim``."""
        view = recent_bottom_view(obs)
        return aim if view is None else view["displacement"]

    def stem_d_max(self, obs: np.ndarray, d_max: float) -> float:
        """[m] the D_max of the stem move (``stem_d_max``): ``d_max`` (the first look's), or the
        container camera's latest detection in ``obs``, ``clip_d_max``-ed, where it has one younger
        than ``BOTTOM_VIEW_MAX_AGE_S``."""
        view = recent_bottom_view(obs) if self.config.stem_d_max == "bottom_view" else None
        return d_max if view is None else clip_d_max(view["diameter"])

    def stem_plan_section(self, index: int = 0) -> tuple[float, float] | None:
        """(D_sec [m], l_SG [m]) of the IR section env ``index``'s stem move plans from (Eq. 9, 11):
        the last valid estimate of its search or alignment; None before there is one."""
        return self._plan_section(self._states[index]) if index < len(self._states) else None

    def _plan_section(self, st: _EnvState) -> tuple[float, float] | None:
        if st.last_section is None:
            return None
        est, mdp1, theta = st.last_section
        return float(est.diameter), float(section_height(mdp1, theta, self.geometry))

    def _start_stem(self, st: _EnvState, disp: np.ndarray, d_max: float) -> None:
        """Eq. 11-13: the z move that leaves ``stem_length_mm`` of stem."""
        section = self._plan_section(st)
        if section is None:
            st.target_z = disp[2]
        else:
            d_sec, l_sg = section
            # D_max is the camera's detection (the paper: from the camera or an IR scan)
            st.target_z = disp[2] + stem_offset_z(mm(self.config.stem_length_mm), d_sec, l_sg, d_max, self.geometry)
        self._enter(st, Phase.STEM)

    def _enter(self, st: _EnvState, phase: Phase) -> None:
        st.phase = phase
        st.time_in_phase = 0.0
