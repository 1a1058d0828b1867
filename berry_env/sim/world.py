"""The simulated world: one Bullet client with the row, the berries, the leaves and the gripper
(the sensors' models are in ``berry_env.perception``, the damage rules in ``berry_env.tasks``).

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

import numpy as np

from berry_env import portable_math as pm
from berry_env.sim.bullet import BulletClient, connect, pybullet
from berry_env.gripper.geometry import GripperGeometry
from berry_env.sim.gripper_body import BODY_LINK, FINGER_LINKS, MOUNT_JOINTS, TRAPDOOR_LINK, GripperBody
from berry_env.sim.sight_world import SightWorld, count_blocked_lines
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

_GRIPPER_PARK = np.array([-5.0, -5.0, 1.0])
"""[m] where the gripper waits between episodes: away from every other body (see ``_recycle``)."""
_NO_WORKSPACE = (np.full(3, -np.inf), np.full(3, np.inf))
_GRIPPER_COLLIDING_LINKS = (BODY_LINK, *FINGER_LINKS, TRAPDOOR_LINK)
"""The gripper's links that collide (the body, the fingers, the trapdoor); the others carry no shape or
a filtered-out marker (``GripperBody``)."""
_GRIPPER_LINK_FILTER = (COLLIDE_DEFAULT, COLLIDE_ALL & ~COLLIDE_GROUND)
"""(group, mask) of those links: they meet everything but the ground."""
_GROUND_HALF = [1.0, 1.0, 0.1]
"""[m] half extents of the ground box (see ``_build``)."""
_GUTTER_HALF = [0.6, GUTTER_WIDTH / 2.0, GUTTER_DEPTH / 2.0]
_GUTTER_CENTRE = [0.0, GUTTER_WIDTH / 2.0 + 0.01, GUTTER_UNDERSIDE + GUTTER_DEPTH / 2.0]
"""[m] the gutter box's half extents and centre (ours: 1.2 m of the row, its underside at
``GUTTER_UNDERSIDE``, 1 cm behind the world origin's plane)."""
_LEAF_BUILD_SIZE = 0.05
"""[m] size the pooled leaves are built at (and parked at, well apart); each episode scales them."""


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
    call still goes to this client's own physics server, connected by ``berry_env.sim.bullet``
    (which writes nothing to standard output)."""

    def __init__(self, connection_mode: int) -> None:
        self._shapes = {}
        self._pid = os.getpid()
        self._client = connect(connection_mode)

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
    """The physics of one env: the Bullet bodies and their pools, stepping, the gripper's
    mechanism (mount, fingers, blades, trapdoor), and what can be read from it.

    The public API, which envs, tasks, sensors and controllers use (none of them writes this
    object's attributes):

    * set-up: ``reset(scene, punnet, capacity)`` places a scene's bodies, ``place_gripper``
      puts the gripper at its start with its workspace box, ``set_workspace`` changes the box;
    * commands: ``command(velocity, servo_target)``, ``set_trapdoor(open)``, ``step(periods)``,
      ``cut()``, ``release_berry``, ``move_fruit`` (scripted scenarios), ``look_at`` (the GUI);
    * observers: ``observe(obj)`` registers an object (the task's ``BerryRules``) whose
      ``after_period(world)``, ``on_release(world, i, stem_left, torn)`` and
      ``on_blade_contact(world, i)`` are called as those things happen; ``reset`` drops them;
    * reading: ``fruit_states``, ``fruit_pose``, ``fruit_shoulder_centre``, ``stem_top``,
      ``rest_calyx``, ``peduncle_stretch``, ``mount_position``, ``mount_velocity``,
      ``servo_angle``, ``finger_q``, ``gripper_press_forces``, ``berry_touches``, ``in_punnet``,
      ``ir_beams``, ``ir_beam_berries``, ``count_blocked_lines``, ``fruit_speeds``, ``bodies_inside_world``,
      ``image_client``; and the attributes ``scene``, ``berries``, ``leaves``, ``sim_time``,
      ``pose_version``, ``geometry``, ``sim``, ``servo_spec``, ``mount_spec``, ``materials``,
      ``client`` (the physics' ``BulletClient``, for measurements) and ``sight_client`` (the
      sight world's, likewise).
    """

    def __init__(
        self,
        geometry: GripperGeometry,
        sim: SimSpec,
        servo: ServoSpec,
        mount: MountSpec,
        materials: MaterialSpec,
        gui: bool = False,
        visual: bool = False,
    ) -> None:
        self.geometry = geometry
        self.sim = sim
        self.servo_spec = servo
        self.mount_spec = mount
        self.materials = materials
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
        self.gripper: GripperBody | None = None
        self._pools: tuple[int, int, bool] | None = None
        self._berry_pool: list[tuple[int, float]] = []
        self._leaf_pool: list[tuple[int, float]] = []
        self._observers: list = []
        self.scene: SceneSpec | None = None
        self.berries: list[BerryBody] = []
        self.leaves: list[tuple[int, int]] = []
        self.sim_time = 0.0
        self.pose_version = 0
        """Counts the changes of the bodies' poses (each physics update, a reset, a placed
        gripper, a released or moved berry): what has not changed it has not moved anything."""
        self._sight: SightWorld | None = None
        self.closed = False
        self.allow_sleeping = True
        """Whether berries and leaves at rest may fall asleep (from an episode's second period on).
        Set it False before a reset to keep every body awake all episode (for measurements)."""

    # ------------------------------------------------------------------ reset
    def reset(self, scene: SceneSpec, punnet: bool = False, capacity: tuple[int, int] = (0, 0)) -> None:
        """Set the world up for ``scene`` (with a punnet to empty the container into, if asked),
        the gripper parked until ``place_gripper`` and no observers.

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
        self._observers = []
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
        self._poses_changed()
        self.leaf_uids = {uid for uid, _ in self.leaves}
        if self.mirror is not None:
            if punnet:
                self.mirror.add_punnet(lambda mc: _create_punnet(mc, visual=True))
            self.mirror.place(self.berries, [(uid, spec) for (uid, _), spec in zip(self.leaves, scene.leaves)])
        self.sim_time = 0.0

    def place_gripper(self, start: np.ndarray, workspace_low: np.ndarray, workspace_high: np.ndarray) -> None:
        """Put the gripper origin at ``start`` [m], at rest with its fingers closed and no motion
        commanded, and keep the mount inside the box [``workspace_low``, ``workspace_high``] [m]."""
        self.gripper.reset(start, workspace_low, workspace_high)
        self.gripper.command(np.zeros(3), 0.0)
        self._joints = self.gripper.joint_positions()
        self._poses_changed()

    def _poses_changed(self) -> None:
        """Bodies have moved: drop the cached fruit poses and count the change (``pose_version``)."""
        self._fruit_cache = None
        self.pose_version += 1

    def set_workspace(self, low: np.ndarray, high: np.ndarray) -> None:
        """[m] the box the mount stops at from now on."""
        self.gripper.set_workspace(low, high)

    def look_at(self, point: np.ndarray) -> None:
        """Point the GUI window's camera at ``point`` [m] from the side, as ``render`` does (no-op
        without the GUI)."""
        if self.gui:
            self.mirror.client.resetDebugVisualizerCamera(0.45, 35.0, -10.0, (np.asarray(point) - [0.0, 0.0, 0.03]).tolist())
            self._show()

    def observe(self, observer) -> None:
        """Call ``observer.after_period(world)`` after every control period and
        ``observer.on_release(world, i, stem_left, torn)`` / ``observer.on_blade_contact(world, i)``
        when a berry comes off its plant / a closing blade crosses its fruit, until the next reset."""
        self._observers.append(observer)

    # ------------------------------------------------------------- commands
    def command(self, velocity: np.ndarray, servo_target: float) -> None:
        """Command the mount's velocity [m/s] (world frame; limited by ``MountSpec``) and the servo's
        target angle [rad]; they hold until the next command."""
        self.gripper.command(velocity, servo_target)

    def set_trapdoor(self, open_: bool) -> None:
        """Open (True) or close the container's trapdoor."""
        self.gripper.trapdoor_open = bool(open_)

    def _build(self, pools: tuple[int, int, bool]) -> None:
        """Build the world from scratch: ground, gutter, (punnet), gripper and the body pools,
        then save Bullet's state for ``_recycle``."""
        c = self.client
        n_berries, n_leaves, punnet = pools
        if self._sight is not None:  # copies of the pools being replaced
            self._sight.close()
            self._sight = None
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
        for link in _GRIPPER_COLLIDING_LINKS:
            c.setCollisionFilterGroupMask(self.gripper.uid, link, *_GRIPPER_LINK_FILTER)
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

    def _bounding_sizes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """[m] every berry's length and bounding radius and every leaf's bounding radius, for the
        scene the world holds (computed once per scene)."""
        if getattr(self, "_bounding_scene", None) is not self.scene:
            self._bounding = (np.array([b.spec.shape.length for b in self.berries]),
                              np.array([berry_bounding_radius(b.spec) for b in self.berries]),
                              np.array([leaf_bounding_radius(lf.size, self.materials) for lf in self.scene.leaves]))
            self._bounding_scene = self.scene
        return self._bounding

    def count_blocked_lines(self, index: int, cam: np.ndarray, pts: np.ndarray, gripper_placed: bool,
                            leave_filters: bool = False) -> int:
        """How many of the sight lines from ``cam`` [m] to ``pts`` [m] (points inside berry ``index``)
        another body blocks, the gripper too if ``gripper_placed``; with ``leave_filters`` no
        body's collision filter changes, the lines cast in the sight world
        (``berry_env.sim.sight_world.count_blocked_lines``)."""
        return count_blocked_lines(self, index, cam, pts, gripper_placed, self._bounding_sizes(), self._filters,
                                   self._sight_world() if leave_filters else None)

    @property
    def sight_client(self):
        """The Bullet client of the sight world the camera streams cast their lines in
        (``berry_env.sim.sight_world``), for measurements; None before the first stream image."""
        return None if self._sight is None else self._sight.client

    def _sight_world(self) -> SightWorld:
        """The copy of this world's gripper and body pools the sight lines are cast in without a
        filter change (``berry_env.sim.sight_world``), built at its first use."""
        if self._sight is None:
            client = _CachedBulletClient(connection_mode=pybullet.DIRECT)
            client.unloadPlugin(client.loadPlugin("tinyRendererPlugin"))
            self._sight = SightWorld(
                client, self, self._berry_pool, self._leaf_pool, self._filters,
                {link: _GRIPPER_LINK_FILTER for link in _GRIPPER_COLLIDING_LINKS},
                _GRIPPER_PARK, _NO_WORKSPACE,
            )
        return self._sight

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
        """[rad] the servo's angle now (negative while the cutter runs)."""
        return self.gripper.servo_angle

    @property
    def mount_velocity(self) -> np.ndarray:
        """[m/s] the mount's velocity now (world frame)."""
        return self.gripper.velocity

    # ---------------------------------------------------------------- stepping
    def step(self, periods: int = 1) -> None:
        """Advance the physics by ``periods`` control periods (50 ms each, run by Bullet as
        ``SimSpec.substeps`` internal steps), calling the observers' ``after_period`` after each.

        The servo, the mount and the observers are updated once per period, as the device's
        20 Hz controller would; Bullet keeps the motor targets within a period.
        """
        c, gr, dt = self.client, self.gripper, self.sim.control_period
        for _ in range(periods):
            gr.update_finger_torques(self._joints[FINGER_LINKS[0] : FINGER_LINKS[-1] + 1])
            gr.apply(dt, self._joints[:3].tolist())
            c.stepSimulation()
            if self.sim_time == 0.0:
                self._enable_sleeping()
            self.sim_time += dt
            self._poses_changed()
            self._joints = gr.joint_positions()
            for observer in self._observers:
                observer.after_period(self)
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

    def gripper_press_forces(self) -> np.ndarray | None:
        """[N] per berry, the total normal force of gripper parts on its fruit (not its peduncle)
        now; None when nothing touches the gripper."""
        contacts = self.client.getContactPoints(bodyA=self.gripper.uid)
        if not contacts:
            return None
        force = np.zeros(len(self.berries))
        for ct in contacts:
            i = self.berry_index.get(ct[2])
            if i is not None and ct[4] == -1:  # the fruit, not its peduncle
                force[i] += ct[9]
        return force

    def peduncle_stretch(self) -> np.ndarray:
        """[m] per berry, how much farther its calyx is from its truss point than its peduncle is long."""
        calyx = self.fruit_states()[0]
        return pm.norm(calyx - self._anchors) - self._stem_lengths

    @property
    def has_punnet(self) -> bool:
        """Whether this world has a punnet (a Harvest scene)."""
        return self.punnet is not None

    def berry_touches(self, i: int, what: str) -> bool:
        """Whether berry i is in contact now with ``what``: "ground", "punnet" or "gripper"."""
        other = {"ground": self.ground, "punnet": self.punnet, "gripper": self.gripper.uid}[what]
        if other is None:
            return False
        return bool(self.client.getContactPoints(bodyA=self.berries[i].uid, bodyB=other))

    # ------------------------------------------------------------------ sensing
    def ir_beams(self) -> tuple[np.ndarray, list[str]]:
        """The three IR beams cast now: (distance [m] from each sensor face to what it hits, inf
        where nothing lies within ``IR_RAY_LENGTH``; what each hits: "finger", "berry", "leaf",
        "other" (gutter, ground) or "none")."""
        hits = self._cast_ir_beams()
        dist = [math.inf] * 3
        kinds = ["none"] * 3
        for k, h in enumerate(hits):
            uid = h[0]
            if uid < 0:
                continue
            dist[k] = h[2] * IR_RAY_LENGTH + IR_RAY_INSET  # from the sensor face, where Eq. 5-7 put it
            if uid == self.gripper.uid:
                kinds[k] = "finger"
            elif uid in self.berry_index:
                kinds[k] = "berry"
            elif uid in self.leaf_uids:
                kinds[k] = "leaf"
            else:
                kinds[k] = "other"
        return np.array(dist), kinds

    def ir_beam_berries(self) -> list[int | None]:
        """The index of the berry each of the three IR beams meets first now (None where a beam
        meets another body or nothing): which berry the IR sensors see, for analysis (a sensor
        reads only a distance, ``ir_beams``)."""
        return [self.berry_index.get(h[0]) if h[0] >= 0 else None for h in self._cast_ir_beams()]

    def _cast_ir_beams(self) -> list:
        """Bullet's ``rayTestBatch`` results of the three IR beams cast now."""
        start, end, _ = self.gripper.ir_rays(self._joints[:3], self._joints[FINGER_LINKS[0]:], IR_RAY_LENGTH,
                                             IR_RAY_INSET)
        return self.client.rayTestBatch(start, end)

    # ------------------------------------------------------------------ cutting
    def cut(self) -> list[int]:
        """Close the blades now: every peduncle crossing the cutting position within the blades'
        reach is cut there (``release_berry``); a fruit a blade crosses is reported to the observers
        (``on_blade_contact``).  Returns the cut berries."""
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
                    if math.hypot(p[0] - pos[0], p[1] - pos[1]) - r < g.cutter_blade_radius:
                        for observer in self._observers:
                            observer.on_blade_contact(self, i)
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
        """Free berry i from its plant as a cut at ``stem_left`` [m] above its calyx would (or,
        ``torn``, as its peduncle tearing would), and report it to the observers (``on_release``)."""
        c, b = self.client, self.berries[i]
        if not b.attached:
            raise ValueError(f"berry {i} is already off its plant")
        c.removeConstraint(b.constraint)
        c.changeDynamics(b.uid, -1, activationState=c.ACTIVATION_STATE_WAKE_UP)  # a resting berry may sleep
        b.attached = False
        for observer in self._observers:
            observer.on_release(self, i, stem_left, torn)
        self._poses_changed()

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
        self._poses_changed()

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
            if self._sight is not None:
                self._sight.close()
            clients = [self.client] + ([self.mirror.client] if self.mirror is not None else [])
            for client in clients:
                try:
                    client.disconnect()
                except pybullet.error:
                    pass
            self.closed = True


__all__ = ["BerryWorld", "PUNNET_CENTRE", "PUNNET_SIZE", "BODY_LINK", "MOUNT_JOINTS"]
