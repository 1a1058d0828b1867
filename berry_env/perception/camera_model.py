"""How the cameras err: the ``realistic`` model (the default) and the ``ideal`` one.

``camera_model="ideal"`` is the error model of ``berry_env.perception.camera`` and
``camera_stream`` alone: every detection is of the target, its error renews around the target's
true centre (a Gauss-Markov process with a 0.3 s correlation time in the streams), it reports the
target's exact hidden fraction, and the mount's position is exact.

``camera_model="realistic"`` keeps that error's size and adds what a built robot has
(``CameraModelSpec`` holds every parameter, with its source; ``configs/sensors.yaml`` sets them):

1. *persistent error*: per episode, a hand-eye offset for each camera (``hand_eye_sigma``,
   ``container_offset_sigma``) and, per berry and camera, a unit-normal bias direction ``u``: the
   occlusion part of the detection error, ``detection_occlusion_sigma x hidden``, is
   ``u`` scaled by the hidden fraction now, so it persists while the view stands (which part of
   the berry shows decides it); only the sensor part, ``detection_sigma``, renews from image to
   image (the diameter's error likewise);
2. *detection by candidates*: in each image every ripe berry near the stream's track
   (``CANDIDATE_REACH`` beyond the gate) and in view (hidden at most ``max_hidden``) is a
   candidate, detected with probability ``1 - miss_rate``, with its own error; a false
   detection joins them with probability ``false_positive_rate``; the stream reports the
   detection nearest its track (its last report, or a share ``track_gain`` of the way to it;
   the first look before the first) within ``gate``, and none if none lies within it (with
   ``gate_growth`` above 0 the gate widens while no detection is reported, up to ``gate_max``;
   by default it is fixed).  So a ripe neighbour is reported in the target's place when its
   detection lies nearer the track than the target's: the more it overlaps the target (the
   nearer their centres in the image) and the more the target is hidden (missed, or detected
   with a larger error), the likelier (under a widening gate, also one farther off while the
   track coasts; ``neighbour_candidates=False`` leaves the neighbours out, and
   ``reidentification="perfect"`` reports the target's own detection whenever there is one,
   both ablation switches;
   ``reidentification="appearance"`` gives every detection a re-identification descriptor and
   reports the one within ``appearance_gate`` whose descriptor lies nearest the track's);
3. *a detector score* instead of the exact hidden fraction: ``1 - hidden + score_sigma x n``,
   clipped to [0, 1]; the observation's hidden slot carries ``1 - score``;
4. *the arm's error*: the mount's reported position is its true position plus a per-episode
   offset (``arm_sigma``), in the default observation's displacement and the platform camera's;
   the container camera rides on the gripper, so its displacement, a measurement relative to
   the gripper, has no arm error; the gripper's start is commanded in the arm's frame, so it
   lands off by the offset.

Every detection is in the arm's frame (the robot's own): the platform camera's is true + its
hand-eye offset + its error; the container camera's is true + the arm's offset + its mount's
offset + its error (the arm's reported position plus the camera's measurement).

Every random number of the realistic model comes from a generator of its own (a child of the
env's ``np_random``, spawned at the reset before the task's), drawn in a fixed order: the
episode's offsets and bias directions (and, under ``appearance``, the berries' descriptors) at
the reset (``CameraErrors.draw``), then the first look's score (and descriptor); each stream
draws from its own child.  The ideal model draws nothing extra, so its
episodes keep their bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env import portable_math as pm
from berry_env.config import CAMERA_MODELS, REIDENTIFICATIONS

CANDIDATE_REACH = 0.02
"""[m] a neighbour is looked for as a candidate when its true shoulder centre lies within the
gate plus this of the stream's track (after the camera's own offset): farther, its detection
error would have to exceed 20 mm to reach the gate, more than 4 standard deviations of the
largest error a candidate in view has (2 + 12 x 0.8 = 11.6 mm per axis, of which it would need
20 mm along one line).  Ours, for speed: it saves casting the sight lines to far berries."""


@dataclass(frozen=True)
class CameraModelSpec:
    """The realistic camera model's parameters (SI; ``configs/sensors.yaml``'s ``camera_*`` and
    ``arm_*`` keys in mm).  Each was set from its source before any policy was trained on it."""

    name: str = "realistic"
    """``realistic`` or ``ideal`` (``CAMERA_MODELS``)."""

    hand_eye_sigma: float = 0.002
    """[m] per-axis std of the platform camera's hand-eye offset, drawn once an episode.  Ours:
    the residual of a camera-to-arm calibration at the platform camera's 0.35 m is millimetre
    level (Ali et al., Sensors 19(12) 2837, 2019, compare eight hand-eye methods on real data);
    2 mm per axis.  With the per-berry error the first look's centre then errs by 4.6, 6.2 and
    8.9 mm on average in PickIsolated, PickCluster and PickDense (3-D length, 200 resets each,
    seeds 3,000,000+: ``python benchmarks/first_look_error.py``), beside the 5.7 mm (with shape
    completion) to 8.9 mm (without) mean deviation Ge, Xiong and From report on RealSense
    strawberry images (Biosystems Engineering 197, 2020)."""

    container_offset_sigma: float = 0.0005
    """[m] per-axis std of the container camera's mount offset, drawn once an episode.  Ours: the
    camera is built into the gripper and calibrated on the bench against the finger ring; half a
    millimetre per axis, about a pixel.  The camera: an Intel RealSense D405 at 424 x 240, whose
    minimum depth is 40 mm there (70 mm at 848 x 480; its datasheet's ideal range is 7-50 cm).
    Its detections of the target lie 109-170 mm from it (5th-95th percentile, median 119 mm,
    over 10 PickDense episodes of ``oracle-cameras``, seeds 0-9), where a pixel of its 87 deg
    wide image covers about 0.5 mm; only a berry already in the container comes nearer than
    40 mm."""

    miss_rate: float = 0.046
    """[-] probability that a berry in view goes undetected in an image, each image drawn anew.
    Yu et al. (Computers and Electronics in Agriculture 163, 104846, 2019): Mask R-CNN on field
    strawberry images, recall 95.41 %."""

    false_positive_rate: float = 0.044
    """[-] probability of one false detection in an image.  Yu et al. (as ``miss_rate``):
    precision 95.78 %, so 0.0422 / 0.9578 = 0.044 false detections for each true one, an image
    of the platform camera holding about one berry near the track.  Where the false detection
    lies: uniformly in the gate around the track (only there can it be reported); its score
    uniform in [0.5, 1] (``FALSE_SCORE_RANGE``)."""

    gate: float = 0.02
    """[m] the tracker's association gate: the stream reports the detection nearest its track
    within this distance.  Ours: two-thirds of the mean ripe shoulder diameter (31 mm); a
    detection farther from the track is taken for another berry, and a berry pushed by the
    gripper moves less than this between two images (0.1-0.2 s)."""

    track_gain: float = 1.0
    """[-] the share of the way from the track to a reported detection that the tracker's track
    moves (a fixed-gain filter); 1, the default: the track is the last report.  Ours: 0.5 (about
    a Kalman filter's steady-state gain for a berry that moves some 5 mm an image, seen with some
    6 mm of error) kept the track no better: the teacher (``oracle-cameras``) picked 58 % of 150
    PickDense validation episodes with it, 61 % without (+6 / -11, p = 0.33), and its container
    stream ended 39 % of them out of date, 37 % without (``python benchmarks/track_loss.py
    --tracker --episodes 150``, seeds 3,000,000-3,000,149; ``results/camera_ablation/tracker.md``)."""

    gate_growth: float = 0.0
    """[m/s] how fast the gate widens while the track coasts (no report since its last update):
    ``gate + gate_growth x t`` after ``t`` [s] without one, at most ``gate_max``, back to
    ``gate`` at the next report, so that a track that lost its berry may find it again.  Ours:
    0, a fixed gate.  A coasting gate at the mount's search speed (0.1 m/s, the fastest the
    gripper pushes a berry) up to 35 mm ended 20 % of the teacher's episodes with its container
    stream out of date, against 37 % with the gate fixed, but the teacher picked 65 % of them
    against 61 % (+17 / -11, p = 0.34; up to 50 and 80 mm 63 and 67 %, at 50 and 200 mm/s 61 and
    62 %, none significant; the episodes and command as ``track_gain``'s); and a widening gate
    lets a coasting track take a neighbour farther off (``tests/test_camera_model.py``)."""

    gate_max: float = 0.035
    """[m] the widest a coasting gate grows (the gate itself, where that is wider).  Ours: 35 mm,
    a little more than a mean ripe shoulder diameter (31 mm), so that a coasting track reaches
    about as far as a touching neighbour's centre; only in use with ``gate_growth`` above 0."""

    track_reset: float = 1.0
    """[s] after this long without a report, the stream's track returns to the first look's
    centre (where the target was seen hanging at rest, before the gripper came near) and stays
    there until a detection within the gate is reported; 0: off (the tracker before).  Ours: a
    berry that the gripper knocks from where it hangs swings back to it once the gripper draws
    back, and is near rest after about two swings of its peduncle (0.45-0.67 s each for
    PickDense's 50-110 mm: 1 s), so a track lost for longer is better placed where the berry
    hangs than where it was last seen.
    Knocked targets are how the tracker loses them: ``python benchmarks/knocked_targets.py``."""

    reacquire: float = 0.0
    """[m] re-acquisition by uniqueness: in an image with no detection within the gate, the one
    detection within this distance of the track is reported, and none if two or more are (an
    ambiguous image); 0, the default: off.  Ours: 40 mm, where it is on, rounded up from the 95th
    percentile (36.6 mm, 2.8 standard deviations of a 3-D normal) of the distance between two
    cameras' detections of one berry when one sees it at the most a detection can be hidden (0.8:
    2 + 12 x 0.8 = 11.6 mm per axis) and the other a third hidden (5.6 mm), with the hand-eye (2
    mm) and arm (1 mm) offsets: 13.1 mm per axis together.  Only in use above the gate; the
    neighbours looked for as candidates and the false detections reach this far then.  At 40 mm
    the teacher (``oracle-cameras``) picked 60 % of 100 PickDense validation episodes against the
    tracker's 64 % (+11 / -15, p = 0.56) and the camera student 52 % against 66 % (+9 / -23, p =
    0.02), cutting the wrong berry in 16 % of them against 2-3 % (``berry eval ... --seed 3000000
    --env-kwargs '{"camera_reacquire_mm": 40}'``; docs/experiments.md): kept off."""

    score_sigma: float = 0.1
    """[-] std of the detector score around 1 - hidden fraction.  Ours: a Mask R-CNN score is
    not a calibrated visibility; 0.1 lets two berries a quarter hidden apart (0.25) be told
    apart most of the time and two 1/16 apart rarely."""

    arm_sigma: float = 0.001
    """[m] per-axis std of the arm's position error, drawn once an episode.  Ours: a
    serial arm's repeatability is a tenth of a millimetre (UR5 datasheet: +/-0.1 mm), its
    absolute accuracy after a kinematic calibration about a millimetre; 1 mm per axis."""

    neighbour_candidates: bool = True
    """Whether the ripe neighbours near the track are candidate detections, so that one can be
    reported in the target's place (an identity error).  Ours: True, as a detector sees every
    ripe berry in view; False is an ablation switch that leaves only the target and the false
    detections as candidates (``benchmarks/camera_ablation.py``)."""

    reidentification: str = "tracker"
    """How a stream tells its target from the other detections in an image: ``tracker``, the
    detection nearest the track within the gate (above); ``appearance``, the detection within
    ``appearance_gate`` of the track whose re-identification descriptor lies nearest the track's,
    if within ``appearance_threshold`` of it (a DeepSORT-style association: Wojke, Bewley and
    Paulus, ICIP 2017; see ``CameraErrors.descriptor``); ``perfect``, the target's own detection
    whenever the detector finds it, wherever it lies, else the tracker's choice among the rest.
    Ours: ``tracker``, what the robot's software can do with positions alone; ``appearance`` adds
    a re-identification network's cue; ``perfect`` reads the simulator's identities, no sensor's,
    and is an ablation switch that measures what telling the target from its neighbours
    (re-identification) is worth (``benchmarks/camera_ablation.py``)."""

    appearance_sigma: float = 1.45
    """[-] std of the noise of a detection's re-identification descriptor, per dimension, for an
    unoccluded berry, in units of the spread between berries' descriptors (each berry's is a unit
    normal in ``APPEARANCE_DIMS`` dimensions, drawn once an episode); the noise grows as
    ``1 / sqrt(visible fraction)`` (a descriptor pooled over fewer pixels).  Only in use under
    ``reidentification="appearance"``.  Ours: 1.45 makes a neighbour's unoccluded detection lie
    nearer a single image's descriptor of the target than the target's own next detection in 20 %
    of pairs (a pairwise AUC of 0.8; ``tests/test_camera_model.py`` measures it).  Berries of one
    cultivar look alike, and trackers for static look-alike fruit find appearance a weak cue
    (Saraceni et al., AgriSORT, arXiv 2309.13393, 2023, track grapes by motion alone for that
    reason), so a weak cue is assumed rather than a person re-identification network's."""

    appearance_gate: float = 0.04
    """[m] under ``reidentification="appearance"``, the motion gate: a detection within this of
    the track may be reported, the one whose descriptor lies nearest the track's (DeepSORT gates
    by motion, then matches by appearance).  Ours: 40 mm, the 95th percentile of two cameras'
    disagreement on one berry (as ``reacquire``: 13.1 mm per axis)."""

    def __post_init__(self) -> None:
        if self.reidentification not in REIDENTIFICATIONS:
            raise ValueError(f"camera model: reidentification = {self.reidentification!r} must be one of "
                             f"{list(REIDENTIFICATIONS)}")
        if not isinstance(self.neighbour_candidates, bool):
            raise ValueError(f"camera model: neighbour_candidates = {self.neighbour_candidates!r} must be True or False")
        if self.name not in CAMERA_MODELS:
            raise ValueError(f"camera model: name = {self.name!r} must be one of {list(CAMERA_MODELS)}")
        for field in ("hand_eye_sigma", "container_offset_sigma", "gate", "gate_growth", "gate_max", "track_reset",
                      "reacquire", "score_sigma", "arm_sigma", "appearance_sigma", "appearance_gate"):
            value = getattr(self, field)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value >= 0):
                raise ValueError(f"camera model: {field} = {value!r} must be a finite number >= 0")
        if not (isinstance(self.track_gain, (int, float)) and not isinstance(self.track_gain, bool)
                and 0.0 < self.track_gain <= 1.0):
            raise ValueError(f"camera model: track_gain = {self.track_gain!r} must lie in (0, 1]")
        for field in ("miss_rate", "false_positive_rate"):
            value = getattr(self, field)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 <= value <= 1.0):
                raise ValueError(f"camera model: {field} = {value!r} must lie in [0, 1]")

    @property
    def realistic(self) -> bool:
        return self.name == "realistic"

    @property
    def appearance_threshold(self) -> float:
        """[-] the largest squared descriptor distance, per dimension, at which ``appearance``
        re-identification still takes a detection for the track's berry: ``1 + 2 x
        appearance_sigma^2``, halfway between the expected squared distances of two unoccluded
        single images of one berry (``2 sigma^2``) and of two berries (``2 + 2 sigma^2``).  Ours,
        DeepSORT's rule of a fixed appearance threshold; at the default sigma it rejects 22 % of
        the target's own unoccluded detections against a single image's descriptor and accepts 35
        % of a neighbour's (fewer of both against the track's smoothed descriptor)."""
        return 1.0 + 2.0 * self.appearance_sigma ** 2

    def coasting_gate(self, coasting: float) -> float:
        """[m] the tracker's gate after ``coasting`` [s] without a report: ``gate + gate_growth x
        coasting``, at most ``gate_max`` (or ``gate``, where that is wider)."""
        if self.gate_growth == 0.0:
            return self.gate
        return min(self.gate + self.gate_growth * max(coasting, 0.0), max(self.gate, self.gate_max))


APPEARANCE_DIMS = 16
"""Dimensions of the re-identification descriptors (``CameraModelSpec.appearance_sigma``).  Ours:
the number shapes only the spread of the descriptors' distances (a chi-square's degrees of
freedom); 16 makes the distance between two detections of one berry vary by a third of its mean."""

APPEARANCE_SMOOTHING = 0.9
"""[-] the track's descriptor is ``0.9 x`` itself ``+ 0.1 x`` each reported detection's (an
exponential moving average), starting from the first look's.  Source: the smoothed appearance
feature of JDE (Wang et al., ECCV 2020) and FairMOT (Zhang et al., IJCV 2021), momentum 0.9."""

APPEARANCE_MIN_VISIBLE = 0.2
"""[-] the visible fraction below which the descriptor's noise grows no further (a detection is
made at most 0.8 hidden, ``camera_max_hidden``)."""

FALSE_SCORE_RANGE = (0.5, 1.0)
"""[-] a false detection's score is uniform in this range.  Ours: 0.5 is the usual reporting
threshold of a Mask R-CNN detector; a false detection that passes it scores anywhere above."""

PLATFORM, CONTAINER = 0, 1
"""Index of the platform camera and the container camera in ``CameraErrors``' arrays."""


class CameraErrors:
    """One episode's draws of the realistic model: the cameras' offsets, the arm's offset and a
    bias direction per berry and camera (``draw``), and the generator the first look draws its
    score from."""

    def __init__(self, spec: CameraModelSpec, camera_offsets: np.ndarray, arm_offset: np.ndarray,
                 bias: np.ndarray, rng: np.random.Generator, appearance: np.ndarray | None = None) -> None:
        self.spec = spec
        self.camera_offsets = camera_offsets
        """[m] (2, 3): the platform camera's hand-eye offset, the container camera's mount offset."""
        self.arm_offset = arm_offset
        """[m] (3,): the mount's reported position minus its true position."""
        self.bias = bias
        """[-] (2, n berries, 4): unit-normal bias directions (centre x, y, z; diameter) per camera and berry."""
        self.rng = rng
        self.appearance = appearance
        """[-] (n berries, ``APPEARANCE_DIMS``): each berry's re-identification descriptor (unit
        normals; None unless ``reidentification="appearance"``)."""
        self.first_look_fast: np.ndarray | None = None
        """[-] (4,): the first look's renewing unit draws (the platform stream continues them)."""
        self.first_look_descriptor: np.ndarray | None = None
        """[-] (``APPEARANCE_DIMS``,): the first look's descriptor (under ``appearance``), every stream's first."""

    @classmethod
    def draw(cls, spec: CameraModelSpec, n_berries: int, rng: np.random.Generator) -> CameraErrors:
        """The episode's draws from ``rng``, in this order: 3 normals for the platform camera's
        offset, 3 for the container camera's, 3 for the arm's, then ``2 x n_berries x 4`` for the
        bias directions, then, under ``appearance`` re-identification only, ``n_berries x
        APPEARANCE_DIMS`` for the berries' descriptors."""
        platform = rng.normal(0.0, 1.0, 3) * spec.hand_eye_sigma
        container = rng.normal(0.0, 1.0, 3) * spec.container_offset_sigma
        arm = rng.normal(0.0, 1.0, 3) * spec.arm_sigma
        bias = rng.normal(0.0, 1.0, (2, n_berries, 4))
        appearance = rng.normal(0.0, 1.0, (n_berries, APPEARANCE_DIMS)) if spec.reidentification == "appearance" else None
        return cls(spec, np.stack([platform, container]), arm, bias, rng, appearance)

    def descriptor(self, index: int, hidden: float, rng: np.random.Generator) -> np.ndarray:
        """[-] (``APPEARANCE_DIMS``,) a detection's re-identification descriptor of berry ``index``
        with ``hidden`` (fraction) of it hidden, or of a false detection (``index`` < 0): the
        berry's descriptor plus ``appearance_sigma / sqrt(visible)`` times unit normals (a false
        detection's: unit normals of its own in place of a berry's); ``APPEARANCE_DIMS`` normal
        draws from ``rng`` (twice that for a false detection)."""
        visible = max(1.0 - hidden, APPEARANCE_MIN_VISIBLE)
        base = rng.normal(0.0, 1.0, APPEARANCE_DIMS) if index < 0 else self.appearance[index]
        return base + self.spec.appearance_sigma / math.sqrt(visible) * rng.normal(0.0, 1.0, APPEARANCE_DIMS)

    def score(self, hidden: float, rng: np.random.Generator) -> float:
        """[-] a detector score for a berry ``hidden`` (fraction) hidden: ``1 - hidden +
        score_sigma x n``, clipped to [0, 1] (1 normal draw from ``rng``)."""
        return float(min(max(1.0 - hidden + self.spec.score_sigma * rng.normal(), 0.0), 1.0))

    def error(self, camera: int, index: int, hidden: float, fast: np.ndarray, scene) -> tuple[np.ndarray, float]:
        """A detection's error of berry ``index`` by ``camera`` with ``hidden`` (fraction) of it
        hidden: ([m] centre error (3,), [m] diameter error), from the renewing unit draws
        ``fast`` (4,): ``offset + occlusion_sigma x hidden x u + sigma x fast``, where ``u`` is
        the episode's bias direction of that berry and camera (the arm's offset is the
        caller's)."""
        u = self.bias[camera, index]
        occ = scene.detection_occlusion_sigma * hidden
        centre = self.camera_offsets[camera] + occ * u[:3] + scene.detection_sigma * fast[:3]
        diameter = scene.diameter_occlusion_sigma * hidden * u[3] + scene.diameter_sigma * fast[3]
        return centre, float(diameter)


def only_within(points: list[np.ndarray], track: np.ndarray, radius: float) -> int:
    """Index of the one point in ``points`` [m] within ``radius`` [m] of ``track`` [m], or -1 if
    none or more than one is."""
    inside = [i for i, p in enumerate(points) if float(pm.norm(p - track)) <= radius]
    return inside[0] if len(inside) == 1 else -1


def _least_within(costs, limit: float) -> int:
    """Index of the least of ``costs`` (None for a candidate left out) that is at most ``limit``,
    or -1 if none is (the first of equals)."""
    best, best_d = -1, limit
    for i, d in enumerate(costs):
        if d is not None and d <= best_d and (best < 0 or d < best_d):
            best, best_d = i, d
    return best


def nearest_in_appearance(points: list[np.ndarray], descriptors: list[np.ndarray], track: np.ndarray,
                          track_descriptor: np.ndarray, gate: float, threshold: float) -> int:
    """Index of the point in ``points`` [m] within ``gate`` [m] of ``track`` [m] whose descriptor
    in ``descriptors`` lies nearest ``track_descriptor``, or -1 if none does within ``threshold``
    (squared distance per dimension, ``CameraModelSpec.appearance_threshold``; the first of equals)."""
    costs = (None if float(pm.norm(p - track)) > gate else float(pm.dot(x - track_descriptor, x - track_descriptor))
             for p, x in zip(points, descriptors))
    return _least_within(costs, threshold * len(track_descriptor))


def nearest_within(points: list[np.ndarray], track: np.ndarray, gate: float) -> int:
    """Index of the point in ``points`` [m] nearest ``track`` [m], or -1 if none lies within
    ``gate`` [m] (the first of equals)."""
    return _least_within((float(pm.norm(p - track)) for p in points), gate)


__all__ = ["APPEARANCE_DIMS", "APPEARANCE_SMOOTHING", "CAMERA_MODELS", "CANDIDATE_REACH", "CONTAINER",
           "FALSE_SCORE_RANGE", "PLATFORM", "CameraErrors", "CameraModelSpec", "nearest_in_appearance",
           "nearest_within", "only_within"]
