"""Berries hanging from their peduncles, and leaves, as PyBullet bodies.

A berry is one rigid body, the fruit: a convex hull of the revolved
``BerryShape`` profile (so the simulation and the controller share one shape
model).  Its peduncle is a massless rigid rod from the calyx, along the stem
direction (the fruit's axis inclined by ``BerrySpec.tilt``), up to the truss,
where it hangs from the plant by a ball joint: a point-to-point constraint
between the rod's top, fixed in the fruit's frame, and the truss point.  The
berry swings away when pushed and gravity brings it back; damping stands for
the stem's internal friction.  The stem's bending is thus lumped at the truss,
and the peduncle neither collides nor weighs anything (our simplifications:
a multi-link stem with joint stiffness cost 5-30x the step time;
a colliding stem needs a body whose shape depends on the berry, see below).
Cutting removes the constraint and the fruit falls.

A leaf is a thin plate held at its petiole by a fixed constraint of limited
force (``MaterialSpec.leaf_holding_force``): it stays where it grows, yields to
a finger and springs back.

**Pooled bodies.**  Every berry's shape is the same shape scaled by its
shoulder diameter (Table I gives only ratios), and every leaf is the same
plate scaled in length and width.  So a world builds its berry and leaf
bodies once, each with its own copy of the one berry hull or the one plate
hull, and an episode only scales, weighs, places and hangs them
(``place_berry``, ``place_leaf``); the bodies it does not use are parked far
away (``park``).  Creating and removing PyBullet bodies every episode costs
0.1-0.4 ms a body and leaks memory in PyBullet 3.2.7 (about 1.7 kB a body, and
6-17 kB a convex hull even across ``resetSimulation``; measured, see
``benchmarks/README.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env import portable_math as pm
from berry_env.berry.shape import BerryShape
from berry_env.sim.specs import MaterialSpec

RIPE_COLOR = (0.80, 0.06, 0.08, 1.0)
UNRIPE_COLOR = (0.72, 0.85, 0.55, 1.0)
LEAF_COLOR = (0.16, 0.45, 0.14, 1.0)

_HULL_AZIMUTHS = 12  # vertices per ring of the berry hull; ours: with the vertices pushed out so the
# polygon's mean radius is the model's, the hull is within +-1.7 % of the model all round (an octagon
# would be +-4 %, which would dominate the IR diameter error)
_HULL_RINGS = 8  # rings along the axis; ours
_HULL_POLYGON = 2.0 / (1.0 + math.cos(math.pi / _HULL_AZIMUTHS))
"""[-] vertex radius of the hull's rings per model radius: their polygons' mean radius is the model's."""
HULL_MARGIN = 0.0003
"""[m] Bullet's collision margin on berry hulls.  Bullet inflates a convex hull by its margin
(default ~1 mm here, seen by the IR rays); ours is 0.3 mm, and the vertices of the reference
hull are pulled in by it, so rays and contacts meet the model's surface (to within 0.15 mm
for berries 15-45 mm wide, whose hulls are the reference one scaled)."""

REFERENCE_DIAMETER = 0.030
"""[m] shoulder diameter of the one berry hull every berry body is scaled from.  Ours: the
middle of the ripe sizes, so the margin's share of the scaling error stays small."""

PARK_ORIGIN = (5.0, 5.0, 0.5)
"""[m] where unused pooled bodies start each episode, 0.2 m apart along x: outside the world box,
far from everything (they fall freely from there, see ``park``)."""


@dataclass(frozen=True)
class BerrySpec:
    """One berry of a scene, in world coordinates (SI)."""

    shoulder_diameter: float
    ripe: bool
    anchor: tuple[float, float, float]
    """[m] where the peduncle hangs from the truss."""
    stem_length: float
    """[m] peduncle length, truss to calyx."""
    stem_diameter: float
    """[m] peduncle diameter (sets the clearance of neighbours at the start; the rod itself is thin)."""
    tilt: float
    """[rad] inclination of the fruit's axis to its peduncle (inclined berries, paper Fig. 12)."""
    tilt_azimuth: float
    """[rad] direction of that inclination."""

    @property
    def shape(self) -> BerryShape:
        return BerryShape(self.shoulder_diameter)


@dataclass(frozen=True)
class LeafSpec:
    """One leaflet: a plate of ``size`` x ``0.8 size`` [m] centred at ``centre``, turned by ``euler`` [rad]."""

    centre: tuple[float, float, float]
    size: float
    euler: tuple[float, float, float]


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) turning unit vector a onto unit vector b.

    Written out for speed (it runs for every berry placed), with the CPU-independent dot
    products of ``portable_math``."""
    a = a / pm.norm(a)
    b = b / pm.norm(b)
    a0, a1, a2 = (float(v) for v in a)
    b0, b1, b2 = (float(v) for v in b)
    axis = np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    s = pm.norm(axis)
    cos = min(max(pm.dot(a, b), -1.0), 1.0)
    if s < 1e-12:
        if cos > 0:
            return np.array([0.0, 0.0, 0.0, 1.0])
        return np.array([1.0, 0.0, 0.0, 0.0])
    angle = math.atan2(s, cos)
    half_sin = math.sin(angle / 2.0)
    return np.array([float(axis[0]) / s * half_sin, float(axis[1]) / s * half_sin, float(axis[2]) / s * half_sin,
                     math.cos(angle / 2.0)])


def _quat_rotate(q, v) -> np.ndarray:
    """Vector v rotated by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = (float(t) for t in q)
    vx, vy, vz = (float(t) for t in v)
    # t = 2 (u x v); v' = v + w t + u x t
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return np.array([
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    ])


def _tilt_quaternion(tilt: float, azimuth: float) -> np.ndarray:
    axis = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    return np.concatenate([axis * math.sin(tilt / 2.0), [math.cos(tilt / 2.0)]])


def berry_hull(shape: BerryShape) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [m] of the fruit's hull (calyx at the origin, axis -z) and its triangle indices."""
    depth = np.linspace(0.0, shape.length, _HULL_RINGS)
    radius = np.asarray(shape.radius_at_depth(depth))
    az = np.linspace(0.0, 2.0 * math.pi, _HULL_AZIMUTHS, endpoint=False)
    verts = [[0.0, 0.0, -HULL_MARGIN]]
    for h, r in zip(depth[:-1], radius[:-1]):
        rv = max(r * _HULL_POLYGON - HULL_MARGIN, 0.0)
        for a in az:
            verts.append([rv * math.cos(a), rv * math.sin(a), -h])
    verts.append([0.0, 0.0, -shape.length + HULL_MARGIN])
    verts = np.array(verts)
    n, rings = _HULL_AZIMUTHS, _HULL_RINGS - 1
    tris = []
    for k in range(n):  # top cap
        tris += [0, 1 + (k + 1) % n, 1 + k]
    for ring in range(rings - 1):
        for k in range(n):
            a, b = 1 + ring * n + k, 1 + ring * n + (k + 1) % n
            c, d = a + n, b + n
            tris += [a, b, d, a, d, c]
    tip = len(verts) - 1
    base = 1 + (rings - 1) * n
    for k in range(n):
        tris += [base + k, base + (k + 1) % n, tip]
    return verts, np.array(tris, dtype=int)


def _mass_properties(shape: BerryShape) -> tuple[float, np.ndarray]:
    """(depth [m] of the centre of mass below the calyx plane, principal inertias per unit
    mass [m^2] about it: across, across, along the axis) of the solid of revolution."""
    h = np.linspace(0.0, shape.length, 801)
    r = np.asarray(shape.radius_at_depth(h))
    area = r**2
    volume = np.trapezoid(area, h)
    hc = float(np.trapezoid(area * h, h) / volume)
    axial = float(np.trapezoid(area * r**2 / 2.0, h) / volume)  # discs: r^2 / 2 each
    across = float(np.trapezoid(area * (r**2 / 4.0 + (h - hc) ** 2), h) / volume)
    return hc, np.array([across, across, axial])


_REFERENCE_SHAPE = BerryShape(REFERENCE_DIAMETER)
_REFERENCE_COM_DEPTH, _REFERENCE_INERTIA = _mass_properties(_REFERENCE_SHAPE)


def berry_body_mesh(diameter: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) [m], triangle indices) of the hull of a berry of shoulder diameter
    ``diameter`` [m] in its body's frame: origin at the centre of mass, axis -z."""
    verts, tris = berry_hull(BerryShape(diameter))
    return verts + np.array([0.0, 0.0, _REFERENCE_COM_DEPTH * diameter / REFERENCE_DIAMETER]), tris


def create_berry_body(client, k: int, diameter: float) -> int:
    """A parked berry body (pool slot ``k``) of shoulder diameter ``diameter`` [m], with its own
    hull (Bullet scales a body's shape itself, so bodies must not share one), origin at the
    centre of mass, axis -z.  No visual shape: pictures show a mirror of it (``render_mirror.py``)."""
    c = client
    verts, _ = berry_body_mesh(diameter)
    col = c.createCollisionShape(c.GEOM_MESH, vertices=verts.tolist())
    uid = c.createMultiBody(1.0, col, -1, park_position(k))
    c.changeDynamics(uid, -1, collisionMargin=HULL_MARGIN)
    return uid


def create_leaf_body(client, k: int, materials: MaterialSpec, size: float) -> int:
    """A parked leaf body (pool slot ``k``): a plate ``size`` x 0.8 ``size`` x ``leaf_thickness`` [m],
    without a visual shape (as a berry body)."""
    c = client
    # a hull of the plate's 8 corners, not a box: Bullet rescales a box's dimensions with a
    # margin added and taken off again, so a box scaled and scaled back is not the box it was
    # (in the last bits: a pooled leaf would carry its history); a hull's vertices stay as built
    half = np.array([size / 2.0 - HULL_MARGIN, 0.4 * size - HULL_MARGIN, materials.leaf_thickness / 2.0 - HULL_MARGIN])
    corners = [[sx * half[0], sy * half[1], sz * half[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    col = c.createCollisionShape(c.GEOM_MESH, vertices=corners)
    uid = c.createMultiBody(materials.leaf_mass, col, -1, park_position(k, row=1))
    c.changeDynamics(uid, -1, collisionMargin=HULL_MARGIN)
    return uid


_BOUND_SAFETY = 0.001
"""[m] added to the bounding radii below, against round-off; ours."""


def berry_bounding_radius(spec: BerrySpec) -> float:
    """[m] radius of a sphere about the fruit's middle (half its length down its axis from the
    calyx) that holds its whole collision hull, margin included."""
    shape = spec.shape
    return (math.hypot(shape.length / 2.0, spec.shoulder_diameter / 2.0 * _HULL_POLYGON)
            + 2.0 * HULL_MARGIN + _BOUND_SAFETY)


def leaf_bounding_radius(size: float, materials: MaterialSpec) -> float:
    """[m] radius of a sphere about a placed leaf's centre that holds its whole plate, margin included."""
    return math.hypot(size / 2.0, 0.4 * size, materials.leaf_thickness / 2.0) + 2.0 * HULL_MARGIN + _BOUND_SAFETY


def park_position(k: int, row: int = 0) -> list[float]:
    """[m] where pool slot ``k`` of ``row`` (0: berries, 1: leaves) waits, far from every scene."""
    return [PARK_ORIGIN[0] + 0.2 * k, PARK_ORIGIN[1] + 0.2 * row, PARK_ORIGIN[2]]


def berry_scaling(spec: BerrySpec, built_diameter: float) -> list[float]:
    """The collision-shape scaling that makes a berry body built at ``built_diameter`` [m] the
    berry of ``spec``."""
    shape_scale = spec.shoulder_diameter / built_diameter
    return [shape_scale, shape_scale, shape_scale]


def leaf_scaling(spec: LeafSpec, built_size: float) -> list[float]:
    """The collision-shape scaling that makes a leaf body built at ``built_size`` [m] the leaf of
    ``spec`` (its plate scaled, its thickness kept)."""
    return [spec.size / built_size, spec.size / built_size, 1.0]


def park(client, uid: int, k: int, row: int) -> None:
    """Put pooled body ``uid`` back to its parking place exactly as it was built: unscaled,
    at rest, with the same mass properties, awake and kept awake.  (Its state must not depend
    on the episodes it served: a parked body left as the last episode had it changes the next
    episode's solver results in the last bits, measured.)

    A parked body falls freely, far from everything, until the next episode puts it back:
    asleep, Bullet would skip the first step after it is placed (its sleeping flag is only
    cleared after a step), and a berry pushed at the start would not move."""
    c = client
    c.unsupportedChangeScaling(uid, [1.0, 1.0, 1.0])
    c.resetBasePositionAndOrientation(uid, park_position(k, row), [0, 0, 0, 1])
    c.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0])
    c.changeDynamics(uid, -1, **_PARKED_DYNAMICS)
    c.changeDynamics(uid, -1, activationState=c.ACTIVATION_STATE_WAKE_UP)
    c.changeDynamics(uid, -1, activationState=c.ACTIVATION_STATE_DISABLE_SLEEPING)


_PARKED_DYNAMICS = dict(mass=0.01, localInertiaDiagonal=[1e-6, 1e-6, 1e-6], lateralFriction=0.5, linearDamping=0.0,
                        angularDamping=0.0)
"""Mass properties of a parked body (ours: any fixed values; a placed body gets its own)."""


@dataclass
class BerryBody:
    """A placed berry: its uid, its constraint to the plant, and what is needed to read it back."""

    uid: int
    spec: BerrySpec
    constraint: int
    mass: float
    com_offset: np.ndarray
    """[m] fruit centre of mass from the calyx, in the fruit's frame (axis -z, origin at the centre of mass)."""
    fruit_axis: np.ndarray
    """unit vector from calyx to tip, in the fruit's frame."""
    stem_top: np.ndarray
    """[m] the peduncle's top (where it hangs from the truss), in the fruit's frame."""
    attached: bool = True


def place_berry(client, uid: int, spec: BerrySpec, materials: MaterialSpec, built_diameter: float) -> BerryBody:
    """Scale (from ``built_diameter`` [m], the one it was created at), weigh and hang pooled
    berry body ``uid`` as ``spec``, at its equilibrium pose."""
    c = client
    shape = spec.shape
    scale = spec.shoulder_diameter / REFERENCE_DIAMETER
    com_depth = _REFERENCE_COM_DEPTH * scale
    mass = materials.berry_density * shape.volume()
    inertia = np.maximum(_REFERENCE_INERTIA * mass * scale**2, materials.min_link_inertia)
    # fruit frame: origin at the centre of mass, axis calyx -> tip along -z; the stem leaves the
    # calyx inclined by the tilt, and its top hangs straight above the centre of mass
    stem_dir = _quat_rotate(_tilt_quaternion(spec.tilt, spec.tilt_azimuth), np.array([0.0, 0.0, 1.0]))
    stem_top = np.array([0.0, 0.0, com_depth]) + stem_dir * spec.stem_length
    q_world = _rotation_between(-stem_top, np.array([0.0, 0.0, -1.0]))
    com_world = np.asarray(spec.anchor) - _quat_rotate(q_world, stem_top)
    c.unsupportedChangeScaling(uid, berry_scaling(spec, built_diameter))
    c.resetBasePositionAndOrientation(uid, com_world.tolist(), q_world.tolist())
    c.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0])
    c.changeDynamics(uid, -1, mass=mass, localInertiaDiagonal=inertia.tolist(), lateralFriction=materials.friction,
                     linearDamping=materials.stem_damping, angularDamping=materials.stem_damping,
                     activationState=c.ACTIVATION_STATE_WAKE_UP)
    c.changeDynamics(uid, -1, activationState=c.ACTIVATION_STATE_DISABLE_SLEEPING)
    constraint = c.createConstraint(uid, -1, -1, -1, c.JOINT_POINT2POINT, [0, 0, 0], stem_top.tolist(),
                                    list(spec.anchor))
    c.changeConstraint(constraint, maxForce=materials.stem_holding_force)
    return BerryBody(uid=uid, spec=spec, constraint=constraint, mass=mass,
                     com_offset=np.array([0.0, 0.0, -com_depth]), fruit_axis=np.array([0.0, 0.0, -1.0]),
                     stem_top=stem_top)


def place_leaf(client, uid: int, spec: LeafSpec, materials: MaterialSpec, built_size: float) -> int:
    """Scale (from ``built_size`` [m], the one it was created at) and place pooled leaf body
    ``uid`` as ``spec``, held by its petiole; returns the constraint."""
    c = client
    orn = c.getQuaternionFromEuler(list(spec.euler))
    c.unsupportedChangeScaling(uid, leaf_scaling(spec, built_size))
    c.resetBasePositionAndOrientation(uid, list(spec.centre), orn)
    c.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0])
    # a plate's inertia: m (b^2 + c^2) / 12 about each axis, thickness negligible against size
    lx, ly = spec.size, 0.8 * spec.size
    m = materials.leaf_mass
    inertia = [max(m * ly**2 / 12.0, materials.min_link_inertia), max(m * lx**2 / 12.0, materials.min_link_inertia),
               m * (lx**2 + ly**2) / 12.0]
    c.changeDynamics(uid, -1, mass=m, localInertiaDiagonal=inertia, lateralFriction=materials.friction, linearDamping=0.5,
                     angularDamping=0.5, activationState=c.ACTIVATION_STATE_WAKE_UP)
    c.changeDynamics(uid, -1, activationState=c.ACTIVATION_STATE_DISABLE_SLEEPING)
    cons = c.createConstraint(uid, -1, -1, -1, c.JOINT_FIXED, [0, 0, 0], [0, 0, 0], list(spec.centre),
                              childFrameOrientation=orn)
    c.changeConstraint(cons, maxForce=materials.leaf_holding_force)
    return cons
