"""Berries hanging from their peduncles, and leaves, as PyBullet bodies.

A berry is one multibody of two rigidly joined links: the fruit (a convex
hull of the revolved ``BerryShape`` profile, so the simulation and the
controller share one shape model) and its peduncle (a capsule from the calyx
up to the truss).  The top of the peduncle hangs from the plant by a ball
joint (a point-to-point constraint): the berry swings away when pushed and
gravity brings it back; angular damping stands for the stem's internal
friction.  The stem's bending is thus lumped at the truss (our simplification:
a multi-link stem with joint stiffness costs 5-30x the step time, see issue 3).
Cutting removes the constraint and the peduncle's collision, and the fruit falls.

A leaf is a thin plate held at its petiole by a fixed constraint of limited
force (``MaterialSpec.leaf_holding_force``): it stays where it grows, yields to
a finger and springs back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env.berry.shape import BerryShape
from berry_env.sim.specs import MaterialSpec

RIPE_COLOR = (0.80, 0.06, 0.08, 1.0)
UNRIPE_COLOR = (0.72, 0.85, 0.55, 1.0)
STEM_COLOR = (0.30, 0.55, 0.20, 1.0)
LEAF_COLOR = (0.16, 0.45, 0.14, 1.0)

_HULL_AZIMUTHS = 12  # vertices per ring of the berry hull; ours: with the vertices pushed out so the
# polygon's mean radius is the model's, the hull is within +-1.7 % of the model all round (an octagon
# would be +-4 %, which would dominate the IR diameter error)
_HULL_RINGS = 8  # rings along the axis; ours
HULL_MARGIN = 0.0003
"""[m] Bullet's collision margin on berry hulls.  Bullet inflates a convex hull by its margin
(default ~1 mm here, seen by the IR rays); ours is 0.3 mm, and the vertices are pulled in by it,
so rays and contacts meet the model's surface."""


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
    """Quaternion (x, y, z, w) turning unit vector a onto unit vector b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    cos = float(np.clip(a @ b, -1.0, 1.0))
    if s < 1e-12:
        if cos > 0:
            return np.array([0.0, 0.0, 0.0, 1.0])
        return np.array([1.0, 0.0, 0.0, 0.0])
    angle = math.atan2(s, cos)
    axis = axis / s
    return np.concatenate([axis * math.sin(angle / 2.0), [math.cos(angle / 2.0)]])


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
    polygon = 2.0 / (1.0 + math.cos(math.pi / _HULL_AZIMUTHS))  # vertex radius / model radius
    verts = [[0.0, 0.0, -HULL_MARGIN]]
    for h, r in zip(depth[:-1], radius[:-1]):
        rv = max(r * polygon - HULL_MARGIN, 0.0)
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


def _centroid_depth(shape: BerryShape) -> float:
    h = np.linspace(0.0, shape.length, 801)
    area = np.asarray(shape.radius_at_depth(h)) ** 2
    return float(np.trapezoid(area * h, h) / np.trapezoid(area, h))


@dataclass
class BerryBody:
    """A built berry: its uid, its constraint to the plant, and what is needed to read it back."""

    uid: int
    spec: BerrySpec
    constraint: int
    mass: float
    com_offset: np.ndarray
    """[m] fruit centre of mass from the calyx, in the fruit link's frame."""
    fruit_axis: np.ndarray
    """unit vector from calyx to tip, in the fruit link's frame."""
    attached: bool = True


def build_berry(client, spec: BerrySpec, materials: MaterialSpec, visual: bool) -> BerryBody:
    """Create one hanging berry at its equilibrium pose and hang it from ``spec.anchor``."""
    c = client
    shape = spec.shape
    tilt_q = _tilt_quaternion(spec.tilt, spec.tilt_azimuth)
    verts, tris = berry_hull(shape)
    verts = np.array([_quat_rotate(tilt_q, v) for v in verts])
    axis = _quat_rotate(tilt_q, np.array([0.0, 0.0, -1.0]))
    fruit_mass = materials.berry_density * shape.volume()
    com = axis * _centroid_depth(shape)
    stem_len = spec.stem_length
    stem_r = spec.stem_diameter / 2.0
    stem_mass = materials.stem_density * math.pi * stem_r**2 * stem_len
    # equilibrium: the pivot -> centre of mass line hangs vertically
    pivot = np.array([0.0, 0.0, stem_len])
    com_total = (fruit_mass * com + stem_mass * pivot / 2.0) / (fruit_mass + stem_mass)
    q_world = _rotation_between(com_total - pivot, np.array([0.0, 0.0, -1.0]))
    base_pos = np.asarray(spec.anchor) - _quat_rotate(q_world, pivot)

    fruit_col = c.createCollisionShape(c.GEOM_MESH, vertices=verts.tolist())
    stem_col = c.createCollisionShape(c.GEOM_CAPSULE, radius=stem_r, height=max(stem_len - 2 * stem_r, 1e-4))
    fruit_vis = stem_vis = -1
    if visual:
        color = RIPE_COLOR if spec.ripe else UNRIPE_COLOR
        fruit_vis = c.createVisualShape(c.GEOM_MESH, vertices=verts.tolist(), indices=tris.tolist(), rgbaColor=color)
        stem_vis = c.createVisualShape(c.GEOM_CAPSULE, radius=stem_r, length=stem_len, rgbaColor=STEM_COLOR)
    uid = c.createMultiBody(
        baseMass=fruit_mass,
        baseCollisionShapeIndex=fruit_col,
        baseVisualShapeIndex=fruit_vis,
        basePosition=base_pos.tolist(),
        baseOrientation=q_world.tolist(),
        baseInertialFramePosition=com.tolist(),
        linkMasses=[stem_mass],
        linkCollisionShapeIndices=[stem_col],
        linkVisualShapeIndices=[stem_vis],
        linkPositions=[[0.0, 0.0, stem_len / 2.0]],
        linkOrientations=[[0, 0, 0, 1]],
        linkInertialFramePositions=[[0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]],
        linkParentIndices=[0],
        linkJointTypes=[c.JOINT_FIXED],
        linkJointAxis=[[0, 0, 1]],
    )
    floor = materials.min_link_inertia
    for link in (-1, 0):
        inertia = [max(floor, v) for v in c.getDynamicsInfo(uid, link)[2]]
        c.changeDynamics(uid, link, localInertiaDiagonal=inertia, lateralFriction=materials.friction,
                         linearDamping=materials.stem_damping, angularDamping=materials.stem_damping)
    c.changeDynamics(uid, -1, collisionMargin=HULL_MARGIN, activationState=c.ACTIVATION_STATE_ENABLE_SLEEPING)
    constraint = c.createConstraint(
        uid, 0, -1, -1, c.JOINT_POINT2POINT, [0, 0, 0], [0.0, 0.0, stem_len / 2.0], list(spec.anchor)
    )
    return BerryBody(uid=uid, spec=spec, constraint=constraint, mass=fruit_mass, com_offset=com, fruit_axis=axis)


def build_leaf(client, spec: LeafSpec, materials: MaterialSpec, visual: bool) -> tuple[int, int]:
    """Create one leaflet held by its petiole; returns (body uid, constraint uid)."""
    c = client
    half = [spec.size / 2.0, 0.4 * spec.size, materials.leaf_thickness / 2.0]
    col = c.createCollisionShape(c.GEOM_BOX, halfExtents=half)
    vis = c.createVisualShape(c.GEOM_BOX, halfExtents=half, rgbaColor=LEAF_COLOR) if visual else -1
    orn = c.getQuaternionFromEuler(list(spec.euler))
    uid = c.createMultiBody(materials.leaf_mass, col, vis, list(spec.centre), orn)
    c.changeDynamics(uid, -1, lateralFriction=materials.friction, linearDamping=0.5, angularDamping=0.5,
                     activationState=c.ACTIVATION_STATE_ENABLE_SLEEPING)
    cons = c.createConstraint(uid, -1, -1, -1, c.JOINT_FIXED, [0, 0, 0], [0, 0, 0], list(spec.centre),
                              childFrameOrientation=orn)
    c.changeConstraint(cons, maxForce=materials.leaf_holding_force)
    return uid, cons
