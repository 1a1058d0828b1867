"""The simulated world: one Bullet client with the row, the berries, the leaves and the gripper.

``BerryWorld`` owns its own ``BulletClient`` (never the module-level ``pybullet``
calls, which go to client 0 and would couple envs).  It builds its bodies once
(ground, gutter, gripper and pools of berry and leaf bodies, see
``berry_env.sim.plant``) and reuses them: ``reset`` parks the last episode's
bodies, restores Bullet's state saved right after the build, and scales and
places the new scene's bodies.  Nothing of an episode reaches the next:

* every pooled body is parked exactly as built (scale, mass properties, sleep flags);
* the broadphase is Bullet's simple one, which keeps no pairs of bodies that no
  longer overlap (the default tree broadphase drops them lazily, a few each step,
  so the contact islands of an episode would depend on the episodes before);
* contact pairs are dropped with all bodies apart, then ``restoreState`` resets
  the solver's caches; the gripper's joints and motors are all set again;
* Bullet's per-body rest timer is zeroed in the first step (see ``_enable_sleeping``).

So the same scene and actions give the same episode, bit for bit, whatever ran
before in this process or in a fresh one (tested).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from berry_env import portable_math as pm
from berry_env.berry.shape import BerryShape
from berry_env.gripper.geometry import GripperGeometry
from berry_env.perception.ir_sensor import REFLECTANCE, AmbientLight, IRCalibration, IRSensorSpec, read_counts
from berry_env.sim.gripper_body import BODY_LINK, FINGER_LINKS, MOUNT_JOINTS, TRAPDOOR_LINK, GripperBody
from berry_env.sim.plant import (
    REFERENCE_DIAMETER, BerryBody, berry_bounding_radius, create_berry_body, create_leaf_body, leaf_bounding_radius,
    park, place_berry, place_leaf,
)
from berry_env.sim.render_mirror import RenderMirror
from berry_env.sim.scene import GUTTER_DEPTH, GUTTER_UNDERSIDE, GUTTER_WIDTH, SceneSpec
from berry_env.sim.specs import MaterialSpec, MountSpec, ServoSpec, SimSpec

COLLIDE_DEFAULT, COLLIDE_FRUIT, COLLIDE_GROUND, COLLIDE_LEAF, COLLIDE_ALL = 1, 8, 16, 64, -1
"""Bullet collision filter bits: a pair collides if each one's group meets the other's mask."""
BERRY_GROUP = COLLIDE_DEFAULT | COLLIDE_FRUIT
"""A berry's collision filter group."""

GRAVITY = 9.81
"""[m/s^2] standard gravity."""

WORLD_LOW = np.array([-1.0, -1.0, -0.05])
WORLD_HIGH = np.array([1.0, 1.0, 2.0])
"""[m] the world box; a body outside it is a simulation failure (tested)."""

IR_RAY_LENGTH = 0.060
"""[m] length of each cast IR beam: past the 40 mm calibrated range, so anything
the sensor could see is found; what lies beyond reads as nothing."""

IR_RAY_INSET = 0.0005
"""[m] the beam starts this far inside the finger's inner face, so it cannot hit its own finger."""

CAMERA_OFFSET = np.array([0.0, -0.35, -0.10])
"""[m] the detection camera relative to the target's shoulder: in the aisle, in
front of and a little below the berries, looking at them (paper Fig. 8, 13a)."""

OCCLUSION_RAYS = 48
"""[-] rays from the camera to points on the target's visible side used to measure
how much of it is hidden."""

CALIBRATION_SEED = 20180521
"""Seed of the one simulated calibration run of the device (Fig. 5b).  The
calibration is a fixed property of the gripper, made once, not an episode's
randomness (that comes from the env's ``np_random``)."""

SETTLE_TIME = 0.6
"""[s] the cut sequence waits this long after the blades open for the berry to drop
into the container (a 150 mm fall takes 0.18 s; the rest lets it come to rest)."""

PUNNET_CENTRE = (-0.30, 0.0, 0.50)
"""[m] where the punnet stands (the middle of its floor): at the start of the row, below the
berries.  Ours."""

PUNNET_SIZE = (0.18, 0.12, 0.05)
"""[m] inside length, width and depth of the punnet: a 500 g retail punnet.  Ours."""

_PUNNET_FLOOR_DEPTH = 0.03
"""[m] how far the punnet floor's collision box reaches below the floor's top (the tray it stands
on).  Ours: with the 3 mm floor alone, ``tests/test_baseline.py::test_harvest_controller_runs_a_row_end_to_end``
found a berry of seed 2 that the berries emptied after it pressed through the floor to the ground
(17 of 18 picked berries in the punnet); a berry falling the 9 cm from the container's floor to the
punnet's arrives at 1.3 m/s, 11 mm per physics step, and 30 mm is about three of them."""
FINGER_SETTLE_TIME = 0.1
"""[s] pause with the fingers closed before the cutter runs."""


_GRIPPER_PARK = np.array([-5.0, -5.0, 1.0])
"""[m] where the gripper waits between episodes: away from every other body (see ``_recycle``)."""
_NO_WORKSPACE = (np.full(3, -np.inf), np.full(3, np.inf))
_GROUND_HALF = [1.0, 1.0, 0.1]
"""[m] half extents of the ground box (see ``_build``)."""
_GUTTER_HALF = [0.6, GUTTER_WIDTH / 2.0, GUTTER_DEPTH / 2.0]
_GUTTER_CENTRE = [0.0, GUTTER_WIDTH / 2.0 + 0.01, GUTTER_UNDERSIDE + GUTTER_DEPTH / 2.0]
"""[m] the gutter box's half extents and centre (ours: 1.2 m of the row, its underside at
``GUTTER_UNDERSIDE``, 1 cm behind the world origin's plane)."""
_LEAF_BUILD_SIZE = 0.05
"""[m] size the pooled leaves are built at (and parked at, well apart); each episode scales them."""


@dataclass
class Detection:
    """What the RGB-D camera reports about the target (SI, world frame)."""

    shoulder_centre: np.ndarray
    shoulder_diameter: float
    occlusion: float
    """[-] fraction of the target's visible side hidden behind other things."""


@dataclass
class EpisodeState:
    """What has happened to each berry this episode."""

    n: int
    damaged: np.ndarray = field(init=False)
    cut: np.ndarray = field(init=False)
    torn: np.ndarray = field(init=False)
    """off the plant without a cut: the peduncle tore (``MaterialSpec.stem_tear_stretch``)."""
    in_container: np.ndarray = field(init=False)
    on_ground: np.ndarray = field(init=False)
    landed: np.ndarray = field(init=False)
    in_punnet: np.ndarray = field(init=False)
    on_gripper: np.ndarray = field(init=False)
    """off the plant and touching the gripper outside its container (carried in or on the open
    fingers, say), and in none of the container, the punnet or the ground: updated every period."""
    container_order: list = field(init=False)
    release_height: np.ndarray = field(init=False)
    stem_length_left: np.ndarray = field(init=False)
    max_press_force: np.ndarray = field(init=False)
    damage_cause: list = field(init=False)

    def __post_init__(self) -> None:
        self.damaged = np.zeros(self.n, dtype=bool)
        self.cut = np.zeros(self.n, dtype=bool)
        self.torn = np.zeros(self.n, dtype=bool)
        self.in_container = np.zeros(self.n, dtype=bool)
        self.on_ground = np.zeros(self.n, dtype=bool)
        self.landed = np.zeros(self.n, dtype=bool)
        self.in_punnet = np.zeros(self.n, dtype=bool)
        self.on_gripper = np.zeros(self.n, dtype=bool)
        self.container_order: list[int] = []
        self.release_height = np.full(self.n, np.nan)
        self.stem_length_left = np.full(self.n, np.nan)
        self.max_press_force = np.zeros(self.n)
        self.damage_cause = [""] * self.n


def _create_punnet(c, visual: bool) -> int:
    """A static open tray at ``PUNNET_CENTRE`` (a compound of a floor and four walls) in client
    ``c``: with ``visual`` the picture's body (its visual only), else the physics' (its collision
    shape only, colliding with fruit only)."""
    (lx, ly, depth), t = PUNNET_SIZE, 0.003
    halfs = [[lx / 2, ly / 2, t / 2], [t / 2, ly / 2, depth / 2], [t / 2, ly / 2, depth / 2],
             [lx / 2, t / 2, depth / 2], [lx / 2, t / 2, depth / 2]]
    poss = [[0, 0, t / 2], [-lx / 2, 0, depth / 2], [lx / 2, 0, depth / 2], [0, -ly / 2, depth / 2],
            [0, ly / 2, depth / 2]]
    if visual:
        vis = c.createVisualShapeArray(shapeTypes=[c.GEOM_BOX] * 5, halfExtents=halfs, visualFramePositions=poss,
                                       rgbaColors=[[0.2, 0.4, 0.8, 1.0]] * 5)
        return c.createMultiBody(0.0, -1, vis, list(PUNNET_CENTRE))
    # the floor's collision box reaches _PUNNET_FLOOR_DEPTH below its top, so that berries pressed
    # onto it by the ones falling in after them cannot pass through it (as through a 3 mm plate)
    halfs[0] = [lx / 2, ly / 2, (t + _PUNNET_FLOOR_DEPTH) / 2]
    poss[0] = [0, 0, (t - _PUNNET_FLOOR_DEPTH) / 2]
    col = c.createCollisionShapeArray(shapeTypes=[c.GEOM_BOX] * 5, halfExtents=halfs, collisionFramePositions=poss)
    uid = c.createMultiBody(0.0, col, -1, list(PUNNET_CENTRE))
    c.setCollisionFilterGroupMask(uid, -1, COLLIDE_GROUND, COLLIDE_FRUIT)
    return uid


def _require_display() -> None:
    """RuntimeError unless PyBullet's GUI can open a window: on Linux it needs an X display, and
    without one PyBullet ends the whole process ("cannot connect to X server") instead of raising."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise RuntimeError("render_mode='human' opens PyBullet's GUI window, which needs a display, and DISPLAY "
                           "is not set; use render_mode='rgb_array' for images (env.render() returns them)")


class _CachedBulletClient(BulletClient):
    """pybullet_utils' BulletClient, which builds a new ``functools.partial`` on every
    attribute lookup (and looks constants up through ``inspect``); this one keeps each bound
    function and constant after its first use (30 lookups an env step, 70 a reset).  Every
    call still goes to this client's own physics server."""

    def __getattr__(self, name):
        attribute = super().__getattr__(name)
        if name != "disconnect":
            self.__dict__[name] = attribute
        return attribute


def _rotate_many(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows of v (n, 3) rotated by the unit quaternions q (n, 4) = (x, y, z, w)."""
    ux, uy, uz, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    tx, ty, tz = 2.0 * (uy * vz - uz * vy), 2.0 * (uz * vx - ux * vz), 2.0 * (ux * vy - uy * vx)
    out = np.empty_like(v)
    out[:, 0] = vx + w * tx + (uy * tz - uz * ty)
    out[:, 1] = vy + w * ty + (uz * tx - ux * tz)
    out[:, 2] = vz + w * tz + (ux * ty - uy * tx)
    return out


class BerryWorld:
    """The physics of one env: build, step, sense, cut."""

    def __init__(
        self,
        geometry: GripperGeometry,
        sim: SimSpec,
        servo: ServoSpec,
        mount: MountSpec,
        materials: MaterialSpec,
        ir_spec: IRSensorSpec,
        led_filter: bool,
        calibration: str,
        gui: bool = False,
        visual: bool = False,
    ) -> None:
        self.geometry = geometry
        self.sim = sim
        self.servo_spec = servo
        self.mount_spec = mount
        self.materials = materials
        self.ir_spec = ir_spec
        self.led_filter = led_filter
        # The physics client never has pictures.  A world with pictures (render_mode="rgb_array",
        # depth images) or with the GUI (render_mode="human") keeps the pooled physics world of a
        # world without, and shows it in a RenderMirror (render_mirror.py) in a client of its own:
        # a DIRECT one, or with ``gui`` Bullet's GUI window.  The same episodes either way, and no
        # memory growth per reset.
        self.gui = gui
        if gui:
            _require_display()
        self.client = _CachedBulletClient(connection_mode=pybullet.DIRECT)
        # no pictures in this client: the renderer plugin only costs time per body built
        self.client.unloadPlugin(self.client.loadPlugin("tinyRendererPlugin"))
        self.mirror: RenderMirror | None = None
        if visual or gui:
            mirror_client = _CachedBulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
            if gui:  # the bare scene: no side panels, no shadows
                mirror_client.configureDebugVisualizer(mirror_client.COV_ENABLE_GUI, 0)
                mirror_client.configureDebugVisualizer(mirror_client.COV_ENABLE_SHADOWS, 0)
            self.mirror = RenderMirror(
                mirror_client, _GROUND_HALF, _GUTTER_HALF, _GUTTER_CENTRE,
                lambda c: GripperBody(c, geometry, servo, mount, materials, _GRIPPER_PARK, *_NO_WORKSPACE, True).uid,
                materials,
            )
        if calibration == "ideal":
            self.calibration = IRCalibration.ideal(ir_spec)
        else:
            self.calibration = IRCalibration.measure(np.random.default_rng(CALIBRATION_SEED), ir_spec)
        self.gripper: GripperBody | None = None
        self._pools: tuple[int, int, bool] | None = None
        self._berry_pool: list[tuple[int, float]] = []
        self._leaf_pool: list[tuple[int, float]] = []
        self.berries: list[BerryBody] = []
        self.leaves: list[tuple[int, int]] = []
        self.sim_time = 0.0
        self.closed = False
        self.allow_sleeping = True
        """Whether berries and leaves at rest may fall asleep (from an episode's second period on).
        Set it False before a reset to keep every body awake all episode (for measurements)."""

    # ------------------------------------------------------------------ reset
    def reset(self, scene: SceneSpec, rng: np.random.Generator, punnet: bool = False,
              capacity: tuple[int, int] = (0, 0)) -> Detection:
        """Set the world up for ``scene`` (with a punnet to empty the container into, if asked);
        returns the camera's detection of the target (berry 0).

        The world holds pools of at least ``capacity`` = (berries, leaves) bodies (the most its
        scene config can ask for, so the pools, and with them the episode, do not depend on the
        episodes before).  A world built for the same pools is reused: the bodies of the last
        episode are parked, Bullet's state is restored to the one saved right after building
        (``restoreState``: contact caches and solver warm starts included), and the scene's bodies
        are scaled and placed.  A world with pictures or the GUI shows them in ``self.mirror``.
        """
        c = self.client
        n_berries, n_leaves = len(scene.berries), len(scene.leaves)
        pools = (max(capacity[0], n_berries), max(capacity[1], n_leaves), bool(punnet))
        if pools != self._pools:
            self._build(pools)
        self._recycle()  # also after a build: a fresh world and a reused one must start alike
        self.scene = scene
        self.berries = []
        for k, spec in enumerate(scene.berries):
            uid, built_scale = self._berry_pool[k]
            self.berries.append(place_berry(c, uid, spec, self.materials, built_scale))
        self.leaves = []
        for k, spec in enumerate(scene.leaves):
            uid, built_size = self._leaf_pool[k]
            self.leaves.append((uid, place_leaf(c, uid, spec, self.materials, built_size)))
        self.berry_index = {b.uid: i for i, b in enumerate(self.berries)}
        self._berry_uids = [b.uid for b in self.berries]
        # each fruit's centre-of-mass offset from its calyx, then its axis, in its own frame
        self._fruit_frame_vectors = np.array([b.com_offset for b in self.berries] + [b.fruit_axis for b in self.berries])
        self._shoulder_depths = np.array([b.spec.shape.shoulder_depth for b in self.berries])
        self._anchors = np.array([b.spec.anchor for b in self.berries])
        self._stem_lengths = np.array([b.spec.stem_length for b in self.berries])
        self._fruit_cache = None
        self.leaf_uids = {uid for uid, _ in self.leaves}
        if self.mirror is not None:
            if punnet:
                self.mirror.add_punnet(lambda mc: _create_punnet(mc, visual=True))
            self.mirror.place(self.berries, [(uid, spec) for (uid, _), spec in zip(self.leaves, scene.leaves)])
        self.state = EpisodeState(len(self.berries))
        self.sim_time = 0.0

        detection = self._detect(rng)
        shape = BerryShape(float(np.clip(detection.shoulder_diameter, 0.010, 0.060)))
        g = self.geometry
        axis = np.append(detection.shoulder_centre[:2] + scene.target_offset, 0.0)
        tip_z = detection.shoulder_centre[2] - (shape.length - shape.shoulder_depth)
        start = axis + np.array([0.0, 0.0, tip_z - scene.start_below - g.closed_tip_height])
        self.workspace_low = detection.shoulder_centre + np.array([-0.2, -0.2, -0.30])
        self.workspace_high = detection.shoulder_centre + np.array([0.2, 0.2, 0.10])
        self.gripper.reset(start, self.workspace_low, self.workspace_high)
        self.gripper.command(np.zeros(3), 0.0)
        self.detection = detection
        self.ambient = AmbientLight(
            mean_level=scene.sunlight_mean, level_std=scene.sunlight_std,
            time_constant=scene.sunlight_time_constant, spec=self.ir_spec,
        )
        self.ambient.reset(rng)
        self._joints = self.gripper.joint_positions()
        if self.gui:  # the window looks at the target from the side, as the rgb_array render does
            mc = self.mirror.client
            mc.resetDebugVisualizerCamera(0.45, 35.0, -10.0, (detection.shoulder_centre - [0.0, 0.0, 0.03]).tolist())
            self._show()
        return detection

    def _build(self, pools: tuple[int, int, bool]) -> None:
        """Build the world from scratch: ground, gutter, (punnet), gripper and the body pools,
        then save Bullet's state for ``_recycle``."""
        c = self.client
        n_berries, n_leaves, punnet = pools
        c.resetSimulation(c.RESET_USE_SIMPLE_BROADPHASE)
        c.setPhysicsEngineParameter(
            fixedTimeStep=self.sim.control_period,
            numSubSteps=self.sim.substeps,
            numSolverIterations=self.sim.solver_iterations,
            deterministicOverlappingPairs=1,
            contactBreakingThreshold=self.sim.contact_breaking_threshold,
            contactERP=self.sim.contact_erp,
        )
        c.setGravity(0.0, 0.0, -GRAVITY)
        # the ground as a box, not a plane: a plane's infinite bounding box would pair it with
        # every body in the broadphase (measured: 40 % of the step time); 0.2 m thick, so that a
        # 14 mm berry falling from the gutter (4.3 m/s, 36 mm per physics step) cannot pass through
        ground_half = _GROUND_HALF
        self.ground = c.createMultiBody(0.0, c.createCollisionShape(c.GEOM_BOX, halfExtents=ground_half), -1,
                                        [0, 0, -ground_half[2]])
        self.gutter = c.createMultiBody(0.0, c.createCollisionShape(c.GEOM_BOX, halfExtents=_GUTTER_HALF), -1,
                                        _GUTTER_CENTRE)
        self.punnet = _create_punnet(c, visual=False) if punnet else None
        # The ground collides with fruit only.  With the default filter the ground and the
        # gripper multibody (which never comes near it) cost 60 % of every step in Bullet 3.2.7
        # (measured in benchmarks/env_speed.py's history; cause inside Bullet not found).
        c.setCollisionFilterGroupMask(self.ground, -1, COLLIDE_GROUND, COLLIDE_FRUIT)
        for surface in (self.ground, self.punnet):  # soft, dissipative landings (MaterialSpec.landing_*)
            if surface is not None:
                c.changeDynamics(surface, -1, contactStiffness=self.materials.landing_stiffness,
                                 contactDamping=self.materials.landing_damping)
        self.gripper = GripperBody(
            c, self.geometry, self.servo_spec, self.mount_spec, self.materials, _GRIPPER_PARK, *_NO_WORKSPACE, False,
        )
        for link in (2, *FINGER_LINKS, TRAPDOOR_LINK):
            c.setCollisionFilterGroupMask(self.gripper.uid, link, COLLIDE_DEFAULT, COLLIDE_ALL & ~COLLIDE_GROUND)
        # the reference bodies, scaled when placed
        self._berry_pool = [(create_berry_body(c, k, REFERENCE_DIAMETER),
                             REFERENCE_DIAMETER) for k in range(n_berries)]
        self._leaf_pool = [(create_leaf_body(c, k, self.materials, _LEAF_BUILD_SIZE), _LEAF_BUILD_SIZE)
                           for k in range(n_leaves)]
        self._filters = {uid: (BERRY_GROUP, COLLIDE_ALL) for uid, _ in self._berry_pool}
        self._filters.update({uid: (COLLIDE_LEAF, COLLIDE_ALL & ~COLLIDE_GROUND) for uid, _ in self._leaf_pool})
        for uid, (group, mask) in self._filters.items():
            c.setCollisionFilterGroupMask(uid, -1, group, mask)
        for k, (uid, _) in enumerate(self._berry_pool):
            park(c, uid, k, 0)
        for k, (uid, _) in enumerate(self._leaf_pool):
            park(c, uid, k, 1)
        self._saved_state = c.saveState()
        self._pools = pools
        self.berries, self.leaves = [], []

    def _recycle(self) -> None:
        """Take the last episode's bodies off the plant and back to their parking places, and
        Bullet back to its state right after ``_build``."""
        c = self.client
        for uid, cons in reversed(self.leaves):
            c.removeConstraint(cons)
        for b in reversed(self.berries):
            if b.attached:
                c.removeConstraint(b.constraint)
        for k in reversed(range(len(self.leaves))):
            park(c, self._leaf_pool[k][0], k, 1)
        for k in reversed(range(len(self.berries))):
            park(c, self._berry_pool[k][0], k, 0)
        self.berries, self.leaves = [], []
        self.gripper.reset(_GRIPPER_PARK, *_NO_WORKSPACE)
        # with everything apart, one collision pass drops every contact pair and its cached
        # contact points, and one step with every motor at zero force zeroes the impulses the
        # solver warm-starts the gripper's motors from (both would otherwise carry the last
        # episode into this one, measured); then every body goes back to its saved state
        c.performCollisionDetection()
        c.stepSimulation()
        c.restoreState(self._saved_state)

    def in_punnet(self, point: np.ndarray) -> bool:
        """Whether a world point [m] lies inside the punnet."""
        if self.punnet is None:
            return False
        rel = np.asarray(point) - np.asarray(PUNNET_CENTRE)
        (lx, ly, depth) = PUNNET_SIZE
        return bool(abs(rel[0]) < lx / 2 and abs(rel[1]) < ly / 2 and -0.005 < rel[2] < depth + 0.02)

    def detect(self, rng: np.random.Generator, index: int = 0) -> Detection:
        """The camera's detection of berry ``index`` during an episode (see ``_detect``): the
        gripper may be in the camera's way then."""
        return self._detect(rng, index, gripper_placed=True)

    def _detect(self, rng: np.random.Generator, index: int = 0, gripper_placed: bool = False) -> Detection:
        """The RGB-D detection of the target: truth plus an error that grows with occlusion.

        Occlusion is measured in the sim: rays from the camera to points spread
        over the target's camera-facing side; the share that first hit anything
        else is the hidden fraction.  Error std per axis = sigma + occlusion_sigma x hidden.
        """
        scene, target = self.scene, self.berries[index]
        centre = self.fruit_shoulder_centre(index)
        cam, pts = self.sight_lines(index)
        hidden = self._count_hidden(index, cam, pts, gripper_placed)
        occlusion = hidden / len(pts)
        sigma = scene.detection_sigma + scene.detection_occlusion_sigma * occlusion
        d_sigma = scene.diameter_sigma + scene.diameter_occlusion_sigma * occlusion
        det_centre = centre + rng.normal(0.0, sigma, 3)
        det_diameter = float(target.spec.shoulder_diameter + rng.normal(0.0, d_sigma))
        return Detection(det_centre, det_diameter, occlusion)

    def sight_lines(self, index: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The camera's position [m] and the ``OCCLUSION_RAYS`` points [m] (inside berry ``index``,
        halfway from its camera-facing surface to its axis) that its occlusion rays aim at."""
        target = self.berries[index]
        centre = self.fruit_shoulder_centre(index)
        cam = centre + CAMERA_OFFSET
        shape = target.spec.shape
        # a grid over the projected silhouette, rows along the axis
        u = np.linspace(-0.8, 0.8, 8)
        v = np.linspace(-0.2, 0.9, OCCLUSION_RAYS // 8)
        to_cam = (cam - centre) / pm.norm(cam - centre)
        side = np.cross(to_cam, [0.0, 0.0, 1.0])
        side /= pm.norm(side)
        depth = shape.shoulder_depth + v * (shape.length - shape.shoulder_depth)
        rad = shape.radius_at_depth(np.minimum(np.maximum(depth, 0.0), shape.length))[:, None, None]
        drop = np.zeros((len(v), 1, 3))
        drop[:, 0, 2] = -(depth - shape.shoulder_depth)
        bulge = np.sqrt(np.maximum(0.0, 1 - u * u))[None, :, None]
        pts = (centre + drop + side * u[None, :, None] * rad + to_cam * rad * bulge * 0.5).reshape(-1, 3)
        return cam, pts

    def _count_hidden(self, index: int, cam: np.ndarray, pts: np.ndarray, gripper_placed: bool) -> int:
        """How many of the sight lines from ``cam`` to ``pts`` (points inside berry ``index``,
        halfway to its axis) are blocked by another body.

        No body overlaps the target, so a line is blocked exactly when it meets a body other than
        the target.  Only the lines that pass through some other fruit's or leaf's bounding sphere
        are cast, and only against those bodies (and the gripper, if placed and in the way of some
        line): Bullet's simple broadphase, which determinism needs, tests every ray against every
        body (a ray that meets a hull costs 10-30 us, one that misses ~1 us, measured), so the rest
        are left out of the test by their collision filter group for these rays.  Ground and gutter
        are never in the way."""
        c = self.client
        calyx, axis, _ = self.fruit_states()
        others = [i for i in range(len(self.berries)) if i != index]
        uids = [self.berries[i].uid for i in others] + [uid for uid, _ in self.leaves]
        lengths = np.array([self.berries[i].spec.shape.length for i in others])
        centres = [calyx[others] + axis[others] * (lengths / 2.0)[:, None]] if others else []
        if self.leaves:
            centres.append(np.array([c.getBasePositionAndOrientation(uid)[0] for uid, _ in self.leaves]))
        centres = np.concatenate(centres) if centres else np.zeros((0, 3))
        radii = np.array([berry_bounding_radius(self.berries[i].spec) for i in others]
                         + [leaf_bounding_radius(lf.size, self.materials) for lf in self.scene.leaves])
        seg = pts - cam  # (n, 3)
        rel = centres - cam  # (m, 3)
        t = np.clip(pm.dot(seg[:, None, :], rel[None, :, :]) / pm.dot(seg, seg)[:, None], 0.0, 1.0)  # (n, m)
        gap = cam + t[:, :, None] * seg[:, None, :] - centres[None]
        meets = pm.dot(gap, gap) < radii[None] ** 2
        rays = meets.any(axis=1)
        gripper_in_way = False
        if gripper_placed:  # the gripper's bounding box, from Bullet, against each line (slab test)
            boxes = np.array([c.getAABB(self.gripper.uid, link) for link in range(-1, self.gripper.num_links)])
            low, high = boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_low, t_high = (low - cam) / seg, (high - cam) / seg
            enter = np.nanmax(np.minimum(t_low, t_high), axis=1)
            leave = np.nanmin(np.maximum(t_low, t_high), axis=1)
            through = (enter <= leave) & (leave >= 0.0) & (enter <= 1.0)
            gripper_in_way = bool(through.any())
            rays |= through
        if not rays.any():
            return 0
        left_out = [self.berries[index].uid] + [u for u, needed in zip(uids, meets.any(axis=0)) if not needed]
        mask = COLLIDE_FRUIT | COLLIDE_LEAF | (COLLIDE_DEFAULT if gripper_in_way else 0)
        n = int(rays.sum())
        try:
            for uid in left_out:
                c.setCollisionFilterGroupMask(uid, -1, 0, COLLIDE_ALL)
            hits = c.rayTestBatch([cam.tolist()] * n, pts[rays].tolist(), collisionFilterMask=mask)
        finally:  # each body's own filter back before anything else runs
            for uid in left_out:
                c.setCollisionFilterGroupMask(uid, -1, *self._filters[uid])
        return sum(1 for h in hits if h[0] != -1)

    # ----------------------------------------------------------------- reading
    def fruit_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(calyx, unit axis calyx -> tip, shoulder centre) of every fruit, (n, 3) arrays [m],
        read from Bullet once per physics update and cached (a body moved between updates is seen
        at once only when moved through ``move_fruit``)."""
        if self._fruit_cache is None:
            get_pose = self.client.getBasePositionAndOrientation
            poses = [get_pose(uid) for uid in self._berry_uids]
            com = np.array([p[0] for p in poses])
            q = np.array([p[1] for p in poses])
            n = len(poses)
            turned = _rotate_many(np.concatenate([q, q]), self._fruit_frame_vectors)  # one pass for both
            calyx = com - turned[:n]
            axis = turned[n:]
            shoulder = calyx + axis * self._shoulder_depths[:, None]
            self._fruit_cache = (calyx, axis, shoulder)
        return self._fruit_cache

    def fruit_pose(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(calyx position [m], unit axis calyx -> tip) of berry i in the world."""
        calyx, axis, _ = self.fruit_states()
        return calyx[i], axis[i]

    def stem_top(self, i: int) -> np.ndarray:
        """[m] world position of berry i's peduncle top (at the truss while it hangs)."""
        b = self.berries[i]
        com, q = self.client.getBasePositionAndOrientation(b.uid)
        return np.asarray(com) + _rotate_many(np.array([q]), b.stem_top[None])[0]

    def rest_calyx(self, i: int) -> np.ndarray:
        """[m] where berry i's calyx hangs at rest: straight below its truss point by its peduncle's length."""
        return self._anchors[i] - np.array([0.0, 0.0, self._stem_lengths[i]])

    def fruit_shoulder_centre(self, i: int) -> np.ndarray:
        return self.fruit_states()[2][i]

    def mount_position(self) -> np.ndarray:
        """[m] the gripper origin (centre of the finger-joint circle) in the world."""
        return self._joints[:3].copy()

    def finger_q(self) -> np.ndarray:
        return self._joints[FINGER_LINKS[0] : FINGER_LINKS[-1] + 1].copy()

    @property
    def servo_angle(self) -> float:
        return self.gripper.servo_angle

    # ---------------------------------------------------------------- stepping
    def step(self, periods: int = 1) -> None:
        """Advance the physics by ``periods`` control periods (50 ms each, run by Bullet as
        ``SimSpec.substeps`` internal steps), with damage and container bookkeeping.

        The servo, the mount and the damage checks are updated once per period, as the
        device's 20 Hz controller would; Bullet keeps the motor targets within a period.
        """
        c, gr, dt = self.client, self.gripper, self.sim.control_period
        for _ in range(periods):
            gr.update_finger_torques(self._joints[FINGER_LINKS[0] : FINGER_LINKS[-1] + 1])
            gr.apply(dt, self._joints[:3].tolist())
            c.stepSimulation()
            if self.sim_time == 0.0:
                self._enable_sleeping()
            self.sim_time += dt
            self._fruit_cache = None
            self._joints = gr.joint_positions()
            self._check_press()
            self._check_stems()
            self._check_released()
            if self.gui:  # the window follows every 50 ms period (the cut sequence too)
                self._show()

    def _enable_sleeping(self) -> None:
        """Let the placed berries and leaves fall asleep once at rest (Bullet then skips them).

        Placed bodies start with sleeping disabled for the first period: that zeroes Bullet's
        per-body rest timer, which would otherwise carry over from the episode the pooled body
        served before (and change this episode's results in the last bits, measured)."""
        c = self.client
        if not self.allow_sleeping:  # kept awake (benchmarks/env_speed.py measures what sleeping saves)
            return
        for uid in [b.uid for b in self.berries] + [uid for uid, _ in self.leaves]:
            c.changeDynamics(uid, -1, activationState=c.ACTIVATION_STATE_ENABLE_SLEEPING)

    def _check_press(self) -> None:
        """Bruising: total normal force of gripper parts on each berry's fruit."""
        contacts = self.client.getContactPoints(bodyA=self.gripper.uid)
        if not contacts:
            return
        force = np.zeros(len(self.berries))
        for ct in contacts:
            i = self.berry_index.get(ct[2])
            if i is not None and ct[4] == -1:  # the fruit, not its peduncle
                force[i] += ct[9]
        self.state.max_press_force = np.maximum(self.state.max_press_force, force)
        bruised = (force > self.scene.bruise_force) & ~self.state.damaged
        for i in np.flatnonzero(bruised):
            self.state.damaged[i] = True
            self.state.damage_cause[i] = f"pressed with {force[i]:.2f} N"

    def _check_stems(self) -> None:
        """Tearing: a hanging berry whose calyx is pulled more than ``MaterialSpec.stem_tear_stretch``
        farther from its truss point than its peduncle is long falls off its plant, damaged."""
        calyx = self.fruit_states()[0]
        stretch = pm.norm(calyx - self._anchors) - self._stem_lengths
        over = stretch > self.materials.stem_tear_stretch
        if not over.any():
            return
        for i in np.flatnonzero(over):
            if self.berries[i].attached:
                self.release_berry(i, math.nan, torn=True)
                st = self.state
                if not st.damaged[i]:
                    st.damaged[i] = True
                    st.damage_cause[i] = f"peduncle torn (pulled {stretch[i] * 1e3:.0f} mm from the truss)"

    def _check_released(self) -> None:
        """Falls: a released berry landing on the ground or in the punnet from too high is
        bruised; one inside the container is counted, and beyond the container's capacity
        the latest ones are crushed (ours: the container holds 7-12 berries, paper Sec. II).
        A released berry in none of these places that touches the gripper is marked
        ``on_gripper``."""
        st = self.state
        off = st.cut | st.torn
        if not off.any():
            return
        pos = self.mount_position()
        g = self.geometry
        calyx_all, axis_all, _ = self.fruit_states()
        hard = [self.ground] + ([self.punnet] if self.punnet is not None else [])
        for i in np.flatnonzero(off):
            centre = calyx_all[i] + axis_all[i] * self.berries[i].spec.shape.length / 2.0
            rel = centre - pos
            was_in = st.in_container[i]
            st.in_container[i] = bool(
                math.hypot(rel[0], rel[1]) < g.container_radius and -g.container_height - 0.01 < rel[2] < 0.0
            )
            if was_in and not st.in_container[i]:
                st.release_height[i] = centre[2]  # a new fall starts (the trapdoor opened)
            st.in_punnet[i] = self.in_punnet(centre)
            if st.landed[i] and not (st.on_ground[i] or st.in_punnet[i] or st.in_container[i]):
                # it landed on the punnet's rim, or bounced out of the punnet: it may fall on,
                # and is counted (and judged by its whole drop) where it lands next
                if self.client.getContactPoints(bodyA=self.berries[i].uid, bodyB=self.ground):
                    st.landed[i] = False
            if not st.landed[i] and not st.in_container[i]:
                for surface in hard:
                    if self.client.getContactPoints(bodyA=self.berries[i].uid, bodyB=surface):
                        st.landed[i] = True
                        st.on_ground[i] = surface == self.ground
                        drop = st.release_height[i] - centre[2]
                        if drop > self.scene.drop_height and not st.damaged[i]:
                            st.damaged[i] = True
                            where = "the ground" if surface == self.ground else "the punnet"
                            st.damage_cause[i] = f"dropped {drop:.2f} m onto {where}"
                        break
            st.on_gripper[i] = bool(
                not (st.in_container[i] or st.in_punnet[i] or st.on_ground[i])
                and self.client.getContactPoints(bodyA=self.berries[i].uid, bodyB=self.gripper.uid)
            )
        order = [i for i in st.container_order if st.in_container[i]]
        for i in order[self.scene.container_capacity:]:
            if not st.damaged[i]:
                st.damaged[i] = True
                st.damage_cause[i] = "crushed in an overfull container"

    # ------------------------------------------------------------------ sensing
    def ir_sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One 50 ms IR sample: (filtered counts, true beam distances [m], what was hit [kind codes])."""
        start, end, _ = self.gripper.ir_rays(self._joints[:3], self._joints[FINGER_LINKS[0]:], IR_RAY_LENGTH,
                                             IR_RAY_INSET)
        hits = self.client.rayTestBatch(start, end)
        dist = [math.inf] * 3
        refl = [0.0] * 3
        for k, h in enumerate(hits):
            uid = h[0]
            if uid < 0:
                continue
            dist[k] = h[2] * IR_RAY_LENGTH + IR_RAY_INSET  # from the sensor face, where Eq. 5-7 put it
            if uid == self.gripper.uid:
                refl[k] = REFLECTANCE["finger"]
            elif uid in self.berry_index:
                refl[k] = REFLECTANCE["berry"]
            elif uid in self.leaf_uids:
                refl[k] = REFLECTANCE["leaf"]
            else:
                refl[k] = REFLECTANCE["leaf"] * 0.5  # gutter and ground: far outside the range anyway
        on = self.ambient.advance(self.ir_spec.sample_period - self.ir_spec.led_period, rng)
        off = self.ambient.advance(self.ir_spec.led_period, rng)
        dist_arr = np.array(dist)
        counts = read_counts(dist_arr, np.array(refl), on, off, rng, self.led_filter, self.ir_spec)
        return counts, dist_arr, np.array(refl)

    # ------------------------------------------------------------------ cutting
    def cut(self) -> list[int]:
        """Close the blades now: every peduncle crossing the cutting position within the
        blades' reach is cut there; a blade crossing a fruit damages it.  Returns the cut berries."""
        g = self.geometry
        pos = self.mount_position()
        plane_z = pos[2] + g.cut_height
        cut = []
        for i, b in enumerate(self.berries):
            if not b.attached:
                continue
            calyx, axis = self.fruit_pose(i)
            top = np.array(b.spec.anchor)
            # the blade disc against the fruit: its section at the cutting plane
            if abs(axis[2]) > 1e-6:
                s = (calyx[2] - plane_z) / -axis[2]
                shape = b.spec.shape
                if 0.0 < s < shape.length:
                    p = calyx + axis * s
                    r = float(shape.radius_at_depth(s))
                    if math.hypot(p[0] - pos[0], p[1] - pos[1]) - r < g.cutter_blade_radius and not self.state.damaged[i]:
                        self.state.damaged[i] = True
                        self.state.damage_cause[i] = "cut by the blade"
            # the peduncle: its link is straight from the calyx to the truss
            if not (calyx[2] < plane_z < top[2]):
                continue
            stem_top = self.stem_top(i)
            f = (plane_z - calyx[2]) / (stem_top[2] - calyx[2])
            crossing = calyx + f * (stem_top - calyx)
            if math.hypot(crossing[0] - pos[0], crossing[1] - pos[1]) <= g.cutter_blade_radius:
                self.release_berry(i, pm.norm(crossing - calyx))
                cut.append(i)
        return cut

    def release_berry(self, i: int, stem_left: float, torn: bool = False) -> None:
        """Free berry i from its plant as a cut at ``stem_left`` [m] above its calyx would
        (or, ``torn``, as its peduncle tearing would: not counted as cut)."""
        c, b = self.client, self.berries[i]
        if not b.attached:
            raise ValueError(f"berry {i} is already off its plant")
        c.removeConstraint(b.constraint)
        c.changeDynamics(b.uid, -1, activationState=c.ACTIVATION_STATE_WAKE_UP)  # a resting berry may sleep
        b.attached = False
        st = self.state
        if torn:
            st.torn[i] = True
        else:
            st.cut[i] = True
        st.container_order.append(i)
        st.stem_length_left[i] = stem_left
        calyx, axis = self.fruit_pose(i)
        st.release_height[i] = (calyx + axis * b.spec.shape.length / 2.0)[2]
        self._fruit_cache = None

    def move_fruit(self, i: int, position, orientation=(0.0, 0.0, 0.0, 1.0),
                   linear_velocity=(0.0, 0.0, 0.0)) -> None:
        """Put berry i's body (its centre of mass) at ``position`` [m] with ``orientation`` (a
        quaternion x, y, z, w) and ``linear_velocity`` [m/s], no spin, for scripted scenarios and
        tests.  Goes through this method, not the client: the poses this world reads are cached
        per physics update (``fruit_states``), and this drops the cache.  A hanging berry stays on
        its peduncle's constraint, which pulls it back at the next step."""
        c = self.client
        c.resetBasePositionAndOrientation(self.berries[i].uid, [float(v) for v in position],
                                          [float(v) for v in orientation])
        c.resetBaseVelocity(self.berries[i].uid, [float(v) for v in linear_velocity], [0.0, 0.0, 0.0])
        self._fruit_cache = None

    # ------------------------------------------------------------------ checks
    def bodies_inside_world(self) -> bool:
        c = self.client
        uids = [b.uid for b in self.berries] + [u for u, _ in self.leaves]
        for uid in uids:
            p = np.array(c.getBasePositionAndOrientation(uid)[0])
            if np.any(p < WORLD_LOW) or np.any(p > WORLD_HIGH) or not np.all(np.isfinite(p)):
                return False
        return bool(np.all(np.isfinite(self._joints)))

    def fruit_speeds(self) -> np.ndarray:
        """[m/s] linear speed of every fruit."""
        return pm.norm(np.array([self.client.getBaseVelocity(b.uid)[0] for b in self.berries]).reshape(-1, 3))

    def image_client(self):
        """The Bullet client to take pictures in (``getCameraImage``), up to date: the mirror's,
        synced with the physics now; ValueError for a world built without pictures."""
        if self.mirror is None:
            raise ValueError("this world was built without pictures (visual=False, gui=False)")
        self._show()
        return self.mirror.client

    def _show(self) -> None:
        """Bring the mirror (the GUI window, or the pictures' client) up to date with the physics."""
        self.mirror.sync(self.client, self.gripper.joint_q)

    def close(self) -> None:
        if not self.closed:
            clients = [self.client] + ([self.mirror.client] if self.mirror is not None else [])
            for client in clients:
                try:
                    client.disconnect()
                except pybullet.error:
                    pass
            self.closed = True


__all__ = ["BerryWorld", "Detection", "EpisodeState", "BODY_LINK", "MOUNT_JOINTS"]
