"""A scripted policy that reads privileged simulator state: an upper reference, not a baseline.

``OraclePolicy`` knows the true pose of the target and of its peduncle (which no
sensor on the device gives).  It rises with the fingers closed (a narrow cone
that slips between the berries) until their tips are ``TIP_GAP`` below the
target's tip, opens them there to the true shoulder diameter plus a small
margin, rises until the blades' cutting position sits on the peduncle
``stem_length`` from the calyx (rising only while it is within ``RISE_LATERAL``
of its aim sideways, and, with the fingers open, backing down whenever the
target rides up on the gripper by ``LIFT_BACKOFF``), closes the fingers (they
push the berry a few millimetres as they close), keeps following the peduncle
until it is back within the paper's 1.5 mm, and only then sends the cut.  It
shows what the mechanism can do when perception is perfect; the paper's
controller, which uses only the device's sensors, is in ``baselines/``.  It
follows SB3's ``predict`` interface and keeps three flags per episode (opened,
backing, closing) and whether it has backed off yet, cleared when the env's world holds a new scene (and by
``episode_start`` or ``reset()``), so callers that never say an episode started
still get a fresh one.
"""

from __future__ import annotations

import numpy as np

from berry_env import portable_math as pm
from berry_env.gripper.kinematics import servo_angle_for_opening
from berry_env.units import mm

_GAIN = 5.0
"""[1/s] position error -> mount velocity (full speed, 0.1 m/s, from 20 mm off).  Ours: with 20 /s
(full speed until 5 mm off, the oracle before) the fingers rose into the cluster at full speed,
tore peduncles and set berries swinging; 5 /s gave 73 damage-free picks of 100 against 68 (PickDense,
seeds 4,000,000+, with the margin and aim of ``DEFAULT_MARGIN``'s runs)."""
_TOLERANCE = mm(1.5)
"""[m] the paper's alignment threshold, used here in 3-D: the fingers close and the cut comes
within it (the ``cut_tolerance`` option)."""
_SETTLED_SPEED = 0.01  # [m/s] the mount counts as at rest below this speed (ours)
_CLOSED = 0.01  # [rad] the servo counts as closed below this angle (ours: 0.6 deg, a servo step)
DEFAULT_MARGIN = mm(2.0)
"""[m] opening beyond the true shoulder radius.  Ours: over 100 PickDense episodes (seeds
4,000,000+, the oracle then without its closed rise, at a gain of 20 /s and aiming where the
peduncle crosses the plane 10 mm above the calyx) margins of 0, 2, 4 and 8 mm gave 56, 68, 65 and 52
damage-free picks: a wider mouth swallows neighbours, one with no margin pushes the target away."""
TIP_GAP = mm(5.0)
"""[m] how far below the target's tip the closed finger tips stop while the fingers open.  Ours:
opening there instead of at the start, 40-60 mm below, the fingers part the cluster right under the
target instead of sweeping its neighbours up: 85 damage-free picks of 100 against 74 without the
closed rise (PickDense, seeds 4,000,000+, the oracle before ``RISE_LATERAL`` and ``LIFT_BACKOFF``; gaps of 2,
10 and 20 mm gave 73, 74 and 77)."""
_AT_HOLD = mm(3.0)
"""[m] the closed tips count as at their stop within this distance, and the fingers open (ours;
the ``hold_tolerance`` option)."""
RISE_LATERAL = mm(5.0)
"""[m] the mount rises only while its sideways error to the aim is below this; beyond it, it holds its
height and moves sideways.  Ours: rising at full speed with the berry off to one side pushed it
further aside, the gripper followed it, and the berry was dragged until its peduncle tore (seed
4,000,016).  Over 200 PickDense episodes (seeds 4,000,000+) the oracle picked 165 without
damage with neither this gate nor ``LIFT_BACKOFF``, 178 with a 5 mm gate alone, and, with a 40 mm
back-off, 170 without a gate and 183, 185 and 176 with gates of 4, 5 and 6 mm."""
LIFT_BACKOFF = mm(20.0)
"""[m] once the fingers are open, a target lifted this far above where it hangs at rest rides on the
gripper (wedged on a finger or a neighbour) instead of entering it: the mount goes down at half
speed, with no sideways motion, until the target is back within half of this, and rises again.
Ours: without it, such targets were carried up to 140 mm and the gripper wedged until the time
limit.  Over 200 PickDense episodes (seeds 4,000,000+, with ``RISE_LATERAL``) no back-off
and back-offs at 20, 30, 40 and 60 mm gave 178, 185, 182, 185 and 178 damage-free picks."""
BACKOFF_SPEED = 0.5
"""[-] the descent while backing off (a lifted target, or both camera streams lost), as a fraction of
the mount's search speed: 0.05 m/s.  Ours, set with ``LIFT_BACKOFF``; the paper's controller backs
off at the same speed (``configs/baseline.yaml``'s ``back_off_when_lost_s``)."""
RECENT_DETECTION = 0.3
"""[s] with ``target_from="cameras"``, a container-camera detection at most this old is used, else
the platform camera's latest.  Ours: the streams' default error correlation time
(``CameraStreamSpec.correlation_time_s``, 0.3 s), beyond which an old detection's error says little
about the present one; set before any run on it.  With it the distillation teacher
(``configs/distill/dagger_dense_cameras_aimed.yaml``'s options) picks 90 of 100 PickDense episodes
without damage (seeds 3,000,000+, ``python benchmarks/sensing_ablation.py``, "both cameras")."""
TARGET_SOURCES = ("truth", "cameras")
"""Where the oracle takes the target's position from (its ``target_from`` option)."""


def _with_both_cameras(env):
    """``env.unwrapped``, checked to carry both detection streams (``obs_mode="cameras"``)."""
    base = env.unwrapped
    if getattr(base, "container_stream", None) is None:
        raise ValueError("target_from='cameras' needs an env with obs_mode='cameras', got obs_mode="
                         f"{getattr(base, 'obs_mode', None)!r}")
    return base


def camera_target_error(env) -> np.ndarray:
    """[m] (3 values, world frame) the cameras' error of the target's shoulder centre now: the
    container camera's latest detection if it is at most ``RECENT_DETECTION`` old, else the
    platform camera's latest, minus the true centre (an env with ``obs_mode="cameras"``).  The
    detections are in the arm's frame; an aim the arm reaches by its reported position lands
    off by the arm's offset (``BerryEnv.arm_offset``, zero under the ideal camera model), which
    is taken off here."""
    base = _with_both_cameras(env)
    w, container = base.world, base.container_stream
    if container.latest is not None and container.age(w.sim_time) <= RECENT_DETECTION + 1e-9:
        latest = container.latest
    else:
        latest = base.camera_stream.latest
    return latest.shoulder_centre - base.arm_offset - w.fruit_shoulder_centre(0)


class OraclePolicy:
    """Scripted picking with privileged state; ``env`` is the (wrapped) env it acts in."""

    def __init__(self, env, stem_length: float = mm(10.0), margin: float = DEFAULT_MARGIN,
                 hold_tolerance: float = _AT_HOLD, cut_tolerance: float = _TOLERANCE, target_error=None,
                 realign_before_cut: bool = True, approach_on_first_look: bool = False,
                 target_from: str = "truth", back_off_when_lost: float = 0.0) -> None:
        """``target_error``: None, or a function of no arguments giving [m] (3 values, world frame)
        an error in the oracle's knowledge of where the target is, added to its stop and its cut
        aim at every step (sensing ablations: ``benchmarks/sensing_ablation.py``).
        ``realign_before_cut``: with the fingers closed, cut only once back within
        ``cut_tolerance`` of the aim (the default); False: cut as soon as they are closed and the
        mount has settled (a decision that the closed fingers' own sensors can make: a student
        distilled from the oracle cannot see where the peduncle is once they close).
        ``approach_on_first_look``: place the stop below the target, where the fingers open, by
        the camera's first look (the task's detection) instead of the target's true position (a
        stop that a student can place from its own observation, whose displacement is from that
        detection; its platform camera cannot see the target well while the gripper closes in).
        ``target_from``: ``"truth"`` (the default) or ``"cameras"``: the stop and the cut aim
        placed by where the two detection streams of ``obs_mode="cameras"`` put the target
        (:func:`camera_target_error`), a teacher whose aim a student with those cameras can see;
        the peduncle's lean and the target's lift still come from the simulator.
        ``back_off_when_lost`` [s] (with ``target_from="cameras"``; 0, the default: never): while
        both streams' latest reports are older than this and the fingers are not closing, go down
        at ``BACKOFF_SPEED`` with no sideways motion, so that a target knocked from where it hangs
        can swing back and be seen again (a decision the student can make: the reports' ages are
        in its observation)."""
        if target_from not in TARGET_SOURCES:
            raise ValueError(f"target_from must be one of {TARGET_SOURCES}, got {target_from!r}")
        if target_from == "cameras":
            if target_error is not None:
                raise ValueError("target_from='cameras' sets the target error itself; pass target_error=None")
            _with_both_cameras(env)  # or a clear error now
            target_error = lambda: camera_target_error(env)  # noqa: E731
        if not (isinstance(back_off_when_lost, (int, float)) and not isinstance(back_off_when_lost, bool)
                and back_off_when_lost >= 0):
            raise ValueError(f"back_off_when_lost must be a number of seconds >= 0, got {back_off_when_lost!r}")
        if back_off_when_lost and target_from != "cameras":
            raise ValueError("back_off_when_lost needs target_from='cameras' (it reads the cameras' reports)")
        self.back_off_when_lost = float(back_off_when_lost)
        self.target_from = target_from
        self.env = env
        self.realign_before_cut = bool(realign_before_cut)
        self.approach_on_first_look = bool(approach_on_first_look)
        self.target_error = target_error
        self.stem_length = stem_length
        self.margin = margin
        self.hold_tolerance = hold_tolerance
        self.cut_tolerance = cut_tolerance
        self._opened = False
        self._backing = False
        self._closing = False
        self._backed_off = False
        self._scene = None  # the world's scene the flags belong to

    def reset(self, index: int = 0) -> None:
        """Start a new episode (the evaluator's hook; ``episode_start`` does the same)."""
        self._opened = self._backing = self._closing = self._backed_off = False

    def flags(self) -> np.ndarray:
        """The episode's flags as of the last ``predict``, 0 or 1 (float32): the fingers opened
        at the stop, backing off a lifted target, closing."""
        return np.array([self._opened, self._backing, self._closing], dtype=np.float32)

    def closing(self) -> bool:
        """Whether the oracle is closing on the target (its third flag; as of the last ``predict``)."""
        return self._closing

    def backed_off(self) -> bool:
        """Whether the oracle has backed off a lifted target at some step of this episode (as of
        the last ``predict``)."""
        return self._backed_off

    def cut_aim(self, error: np.ndarray | None = None) -> np.ndarray:
        """[m] where the gripper origin must be for the cutting plane to cut the target's peduncle
        ``stem_length`` from its calyx, along the peduncle (which leans as the berry swings), plus
        ``error`` [m] (by default the ``target_error`` hook's value now, if there is one)."""
        w = self.env.unwrapped.world
        calyx, _ = w.fruit_pose(0)
        stem = w.stem_top(0) - calyx
        point = calyx + stem * (self.stem_length / pm.norm(stem))
        aim = point - np.array([0.0, 0.0, w.geometry.cut_height])
        if error is None and self.target_error is not None:
            error = self.target_error()
        return aim if error is None else aim + error

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        w = self.env.unwrapped.world
        if w.scene is not self._scene or (episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])):
            self._scene = w.scene  # a reset since the last call
            self.reset()
        g = w.geometry
        spec = w.berries[0].spec
        opening = min(spec.shoulder_diameter / 2.0 + self.margin, g.max_opening_radius)
        phi_open = servo_angle_for_opening(opening, g)
        servo = phi_open / g.max_servo_angle * 2.0 - 1.0
        error = None if self.target_error is None else self.target_error()  # once a step
        aim = self.cut_aim(error)
        action = np.zeros(5, dtype=np.float32)
        if self.back_off_when_lost and not self._closing and self._streams_lost():
            action[:3] = (0.0, 0.0, -BACKOFF_SPEED)  # the servo as it is: open stays open, closed stays closed
            action[3] = servo if self._opened else -1.0
            action[4] = -1.0
            return action, state
        if not self._opened:  # closed tips up to TIP_GAP below the target's tip, then open there
            calyx, _ = w.fruit_pose(0)
            stop = np.array([aim[0], aim[1], calyx[2] - spec.shape.length - TIP_GAP - g.closed_tip_height])
            if error is not None:  # aim holds the error already; the stop's height too
                stop[2] += error[2]
            if self.approach_on_first_look:  # the first look's error of the shoulder centre, now
                base = self.env.unwrapped  # the first look is in the arm's frame (see camera_target_error)
                stop = stop + (base.detection.shoulder_centre - base.arm_offset - w.fruit_shoulder_centre(0))
            err = stop - w.mount_position()
            action[:3] = self._velocity_command(err)
            there = pm.norm(err) < self.hold_tolerance
            action[3] = servo if there else -1.0
            action[4] = -1.0
            self._opened = there and w.servo_angle > phi_open - _CLOSED
            return action, state
        err = aim - w.mount_position()
        action[:3] = self._velocity_command(err)
        if not self._closing:  # a target riding up on the gripper: back down until it hangs again
            lift = w.fruit_pose(0)[0][2] - w.rest_calyx(0)[2]
            self._backing = lift > (LIFT_BACKOFF / 2.0 if self._backing else LIFT_BACKOFF)
            self._backed_off = self._backed_off or self._backing
            if self._backing:
                action[:3] = (0.0, 0.0, -BACKOFF_SPEED)
                action[3], action[4] = servo, -1.0
                return action, state
        settled = pm.norm(w.mount_velocity) < _SETTLED_SPEED
        aligned = pm.norm(err) < self.cut_tolerance and settled
        self._closing = self._closing or aligned
        action[3] = -1.0 if self._closing else servo
        ready = aligned if self.realign_before_cut else settled
        action[4] = 1.0 if (self._closing and ready and w.servo_angle < _CLOSED) else -1.0
        return action, state

    def _streams_lost(self) -> bool:
        """Whether both detection streams' latest reports are older than ``back_off_when_lost``."""
        base = self.env.unwrapped
        now = base.world.sim_time
        return all(s.latest is None or s.age(now) > self.back_off_when_lost
                   for s in (base.camera_stream, base.container_stream))

    def _velocity_command(self, err: np.ndarray) -> np.ndarray:
        """The mount's velocity action for a position error ``err`` [m] (P control, saturating; no
        rise while the sideways error exceeds ``RISE_LATERAL``)."""
        v = np.clip(err * _GAIN / self.env.unwrapped.world.mount_spec.search_speed, -1.0, 1.0)
        if pm.hypot(float(err[0]), float(err[1])) > RISE_LATERAL:
            v[2] = min(v[2], 0.0)
        return v
