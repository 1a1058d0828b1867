"""The gripper as one PyBullet multibody, built from ``GripperGeometry`` (paper Fig. 1-3).

Links (index: what):

* 0, 1, 2: the arm mount, prismatic in world x, y, z; link 2 is the gripper
  body itself: the joint ring at the finger-joint plane (z = 0 of the gripper
  frame) and the cylindrical container below it;
* 3-8: the six fingers around the ring, in azimuth order; the active ones
  (carrying IR sensors 1, 2, 3) at ``geometry.ir_sensor_azimuths``, the cover
  fingers between them.  Each is a tapered petal hinged on the joint circle
  about its tangent; joint angle q = theta - theta_0 (0 = closed);
* 9: the trapdoor under the container, hinged at its edge;
* 10, 11: the two cutter blades at ``cut_height``, turning about the axis by
  beta; they have no collision shape, because the paper's cutter is hidden
  inside the closed fingers and the cut is decided geometrically (``cut_plane``).

One servo angle phi drives fingers (phi > 0, via ``finger_angle``) and cutter
(phi < 0, via ``cutter_angle``) at the servo's speed limit; the mount follows
a commanded Cartesian velocity under speed and acceleration limits.
"""

from __future__ import annotations

import math
import numpy as np

from berry_env.gripper.geometry import GripperGeometry
from berry_env.gripper.kinematics import cutter_angle, finger_angle
from berry_env.sim.specs import MaterialSpec, MountSpec, ServoSpec

MOUNT_JOINTS = (0, 1, 2)
MOUNT_ROOT = (0.0, 0.0, 1.8)
"""[m] world position of the mount's fixed root, above the plant and out of the way;
joint positions of the three sliders are the gripper origin minus this."""
_MOUNT_ROOT_ARRAY = np.array(MOUNT_ROOT)
FINGER_LINKS = (3, 4, 5, 6, 7, 8)
TRAPDOOR_LINK = 9
BLADE_LINKS = (10, 11)
BODY_LINK = 2

PLA_COLOR = (0.92, 0.92, 0.88, 1.0)
ACTIVE_COLOR = (0.25, 0.45, 0.85, 1.0)
BLADE_COLOR = (0.75, 0.75, 0.8, 1.0)

_CONTAINER_WALL_SEGMENTS = 8  # boxes approximating the cylindrical wall and the ring; ours
_WALL_THICKNESS = 0.004  # [m] container wall (3D print); ours
_FLOOR_THICKNESS = 0.015  # [m] trapdoor with its sponge pad (paper, Sec. II: soft sponge inside the
# container); thick enough that a berry falling 15 cm (1.7 m/s, 14 mm per physics step) cannot tunnel
_RING_HEIGHT = 0.009  # [m] joint ring below the joint plane; ours (fits the 178 mm, see geometry)
_FINGER_TIP_WIDTH = 0.004  # [m] petal width at the tip; ours
_PETAL_OVERLAP = 1.08  # [-] six petals cover the joint circle with 8 % overlap; ours


def _hull_faces_box_like() -> list[int]:
    """Triangles (both windings, so the petal renders from either side) of the 8-vertex petal.

    Vertex k = 4 * end + 2 * side + face, as built by ``GripperBody._petal_vertices``.
    """
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    tris: list[int] = []
    for a, b, c, d in quads:
        tris += [a, b, c, a, c, d, a, c, b, a, d, c]
    return tris


def finger_azimuths(geometry: GripperGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Azimuths [rad] of all six fingers in link order, and a mask of the active ones."""
    active = np.asarray(geometry.ir_sensor_azimuths, dtype=float)
    cover = active + math.pi / 3.0
    az = np.empty(6)
    az[0::2], az[1::2] = active, cover
    mask = np.zeros(6, dtype=bool)
    mask[0::2] = True
    return az, mask


class GripperBody:
    """Builds and drives the gripper multibody in one Bullet client."""

    def __init__(
        self,
        client,
        geometry: GripperGeometry,
        servo: ServoSpec,
        mount: MountSpec,
        materials: MaterialSpec,
        position: np.ndarray,
        workspace_low: np.ndarray,
        workspace_high: np.ndarray,
        visual: bool,
    ) -> None:
        """Build the gripper in ``client`` and start it as ``reset`` does."""
        self.client = client
        self.geometry = geometry
        self.servo_spec = servo
        self.mount_spec = mount
        self.materials = materials
        self.azimuths, self.active_mask = finger_azimuths(geometry)
        self._active_dirs = [(math.cos(a), math.sin(a)) for a in self.azimuths[self.active_mask]]
        self._mount_forces = [mount.max_force] * 3
        self._phi_table = np.linspace(0.0, geometry.max_servo_angle, 2001)
        self._q_table = np.asarray(finger_angle(self._phi_table, geometry)) - geometry.closed_finger_angle
        # the servo's speed limit carried to the fingers (d theta / d phi is at most ~1.6)
        self._finger_speed = servo.max_speed * float(np.max(np.diff(self._q_table) / np.diff(self._phi_table)))
        self.uid = self._build(visual)
        self.reset(position, workspace_low, workspace_high)

    def set_workspace(self, low: np.ndarray, high: np.ndarray) -> None:
        """[m] the box the mount is confined to from now on."""
        self.workspace_low = np.asarray(low, dtype=float)
        self.workspace_high = np.asarray(high, dtype=float)

    def reset(self, position: np.ndarray, workspace_low: np.ndarray, workspace_high: np.ndarray) -> None:
        """Start an episode: the gripper origin at ``position`` [m], at rest, fingers, trapdoor and
        blades closed, servo at 0, the mount confined to the box ``workspace_low``..``workspace_high`` [m].

        Every joint's state and every motor is set here, so nothing carries over from an episode before.
        """
        c = self.client
        self.set_workspace(workspace_low, workspace_high)
        self.servo_angle = 0.0
        self.servo_target = 0.0
        self.trapdoor_open = False
        self._sent_velocity = None
        self._sent_servo = None
        self._mount_command = [0.0, 0.0, 0.0]
        self._velocity = [0.0, 0.0, 0.0]
        self._finger_torque = (self.servo_spec.closing_torque,) * 6
        for j in range(self._num_links):
            q = float(position[j]) - MOUNT_ROOT[j] if j in MOUNT_JOINTS else 0.0
            c.resetJointState(self.uid, j, q, 0.0)
        # the default velocity motors off; ours are sent by apply()
        joints = range(self._num_links)
        c.setJointMotorControlArray(self.uid, joints, c.VELOCITY_CONTROL, targetVelocities=[0.0] * len(joints),
                                    forces=[0.0] * len(joints))

    # ------------------------------------------------------------------ build
    def _petal_vertices(self) -> list[list[float]]:
        """Petal hull in the finger's joint frame (x radial out, y tangential, z up), closed pose."""
        g = self.geometry
        th = g.closed_finger_angle
        d = np.array([-math.cos(th), 0.0, math.sin(th)])  # along the finger
        n = np.array([math.sin(th), 0.0, math.cos(th)])  # outward normal
        base_w = _PETAL_OVERLAP * 2.0 * math.pi * g.joint_circle_radius / 6.0
        verts = []
        for s, w in ((0.0, base_w), (g.finger_length, _FINGER_TIP_WIDTH)):
            for side in (-0.5, 0.5):
                for t in (0.0, 1.0):
                    p = s * d + side * w * np.array([0.0, 1.0, 0.0]) + t * g.finger_thickness * n
                    verts.append(p.tolist())
        return verts

    def _build(self, visual: bool) -> int:
        c, g, m = self.client, self.geometry, self.materials
        # body: joint ring + container wall segments (one compound shape)
        shapes, halfs, poss, orns = [], [], [], []
        seg = _CONTAINER_WALL_SEGMENTS
        wall_r = g.container_radius + _WALL_THICKNESS / 2.0
        seg_len = 2.0 * wall_r * math.tan(math.pi / seg) + _WALL_THICKNESS
        for k in range(seg):
            a = 2.0 * math.pi * (k + 0.5) / seg
            shapes.append(c.GEOM_BOX)
            halfs.append([_WALL_THICKNESS / 2.0, seg_len / 2.0, g.container_height / 2.0])
            poss.append([wall_r * math.cos(a), wall_r * math.sin(a), -g.container_height / 2.0])
            orns.append(c.getQuaternionFromEuler([0.0, 0.0, a]))
        ring_w = g.joint_circle_radius + g.finger_thickness - g.container_radius
        ring_r = g.container_radius + ring_w / 2.0
        for k in range(seg):
            a = 2.0 * math.pi * (k + 0.5) / seg
            shapes.append(c.GEOM_BOX)
            halfs.append([ring_w / 2.0, ring_r * math.tan(math.pi / seg) + 0.001, _RING_HEIGHT / 2.0])
            poss.append([ring_r * math.cos(a), ring_r * math.sin(a), -_RING_HEIGHT / 2.0])
            orns.append(c.getQuaternionFromEuler([0.0, 0.0, a]))
        body_col = c.createCollisionShapeArray(
            shapeTypes=shapes, halfExtents=halfs, collisionFramePositions=poss, collisionFrameOrientations=orns
        )
        body_vis = -1
        if visual:
            body_vis = c.createVisualShapeArray(
                shapeTypes=shapes, halfExtents=halfs, visualFramePositions=poss, visualFrameOrientations=orns,
                rgbaColors=[[0.85, 0.85, 0.82, 0.55]] * len(shapes),
            )
        petal = self._petal_vertices()
        petal_col = c.createCollisionShape(c.GEOM_MESH, vertices=petal)
        petal_vis = [-1, -1]
        if visual:
            idx = _hull_faces_box_like()
            petal_vis = [
                c.createVisualShape(c.GEOM_MESH, vertices=petal, indices=idx, rgbaColor=ACTIVE_COLOR),
                c.createVisualShape(c.GEOM_MESH, vertices=petal, indices=idx, rgbaColor=PLA_COLOR),
            ]
        door_half = [g.container_radius, g.container_radius, _FLOOR_THICKNESS / 2.0]
        door_col = c.createCollisionShape(c.GEOM_BOX, halfExtents=door_half, collisionFramePosition=[g.container_radius, 0, 0])
        door_vis = (
            c.createVisualShape(c.GEOM_BOX, halfExtents=door_half, visualFramePosition=[g.container_radius, 0, 0],
                                rgbaColor=[0.6, 0.6, 0.6, 1.0])
            if visual else -1
        )
        blade_half = [g.cutter_blade_radius / 2.0, 0.0015, 0.0005]
        blade_vis = (
            c.createVisualShape(c.GEOM_BOX, halfExtents=blade_half, visualFramePosition=[g.cutter_blade_radius / 2.0, 0, 0],
                                rgbaColor=BLADE_COLOR)
            if visual else -1
        )

        # the root and the x, y sliders carry a 1 mm sphere, filtered out of all collisions
        # below, so that every link has a well-defined bounding box up at MOUNT_ROOT
        dummy_col = c.createCollisionShape(c.GEOM_SPHERE, radius=0.001)
        masses, cols, vises, lpos, lorn, parents, jtypes, axes = [], [], [], [], [], [], [], []
        # mount x, y, z (link 2 carries the body)
        for k, axis in enumerate(([1, 0, 0], [0, 1, 0], [0, 0, 1])):
            masses.append(0.05 if k < 2 else self.mount_spec.mass)
            cols.append(dummy_col if k < 2 else body_col)
            vises.append(-1 if k < 2 else body_vis)
            lpos.append([0.0, 0.0, 0.0])
            lorn.append([0, 0, 0, 1])
            parents.append(k)
            jtypes.append(c.JOINT_PRISMATIC)
            axes.append(axis)
        for i, az in enumerate(self.azimuths):
            masses.append(0.010)
            cols.append(petal_col)
            vises.append(petal_vis[0] if self.active_mask[i] else petal_vis[1])
            lpos.append([g.joint_circle_radius * math.cos(az), g.joint_circle_radius * math.sin(az), 0.0])
            lorn.append(c.getQuaternionFromEuler([0.0, 0.0, float(az)]))
            parents.append(BODY_LINK + 1)
            jtypes.append(c.JOINT_REVOLUTE)
            axes.append([0, 1, 0])
        # trapdoor hinged at the container's -x edge, bottom
        masses.append(0.02)
        cols.append(door_col)
        vises.append(door_vis)
        lpos.append([-g.container_radius, 0.0, -g.container_height + _FLOOR_THICKNESS / 2.0])
        lorn.append([0, 0, 0, 1])
        parents.append(BODY_LINK + 1)
        jtypes.append(c.JOINT_REVOLUTE)
        axes.append([0, 1, 0])
        # two blades at the cutting position, turning about the axis
        for sign in (0.0, math.pi):
            masses.append(0.002)
            cols.append(-1)
            vises.append(blade_vis)
            lpos.append([0.0, 0.0, g.cut_height])
            lorn.append(c.getQuaternionFromEuler([0.0, 0.0, sign]))
            parents.append(BODY_LINK + 1)
            jtypes.append(c.JOINT_REVOLUTE)
            axes.append([0, 0, 1])
        n = len(masses)
        uid = c.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=dummy_col,
            baseVisualShapeIndex=-1,
            basePosition=list(MOUNT_ROOT),
            linkMasses=masses,
            linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=vises,
            linkPositions=lpos,
            linkOrientations=lorn,
            linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=parents,
            linkJointTypes=jtypes,
            linkJointAxis=axes,
        )
        floor = m.min_link_inertia
        for link in range(n):
            info = c.getDynamicsInfo(uid, link)
            inertia = [max(floor * 100.0, v) for v in info[2]]
            c.changeDynamics(uid, link, localInertiaDiagonal=inertia, lateralFriction=m.friction,
                             jointDamping=0.0, linearDamping=0.0, angularDamping=0.0)
        for link in (-1, MOUNT_JOINTS[0], MOUNT_JOINTS[1], *BLADE_LINKS):
            c.setCollisionFilterGroupMask(uid, link, 0, 0)
        self._num_links = n
        return uid

    # ---------------------------------------------------------------- driving
    def command(self, mount_velocity: np.ndarray, servo_target: float) -> None:
        """Set the commanded mount velocity [m/s] (world frame) and servo target [rad] for the next steps."""
        self._mount_command = [float(v) for v in mount_velocity]
        g = self.geometry
        self.servo_target = float(min(max(servo_target, g.min_servo_angle), g.max_servo_angle))

    def apply(self, dt: float, mount_position: list[float]) -> list[float]:
        """Advance the servo and the mount's velocity by ``dt`` [s], send the joint motors
        (only what changed), and return the mount position expected after ``dt`` [m].

        Plain floats on purpose: this runs every physics step.
        """
        c, ms = self.client, self.mount_spec
        step = self.servo_spec.max_speed * dt
        self.servo_angle += min(max(self.servo_target - self.servo_angle, -step), step)
        # mount: acceleration-limited, stopped at the workspace boundary
        dv_max = ms.max_acceleration * dt
        v = []
        for k in range(3):
            vk = self._velocity[k] + min(max(self._mount_command[k] - self._velocity[k], -dv_max), dv_max)
            nxt = mount_position[k] + vk * dt
            if (nxt < self.workspace_low[k] and vk < 0.0) or (nxt > self.workspace_high[k] and vk > 0.0):
                vk = 0.0
            v.append(vk)
        self._velocity = v
        if v != self._sent_velocity:
            c.setJointMotorControlArray(
                self.uid, MOUNT_JOINTS, c.VELOCITY_CONTROL, targetVelocities=v, forces=self._mount_forces
            )
            self._sent_velocity = v
        servo_key = (self.servo_angle, self._finger_torque, self.trapdoor_open)
        if servo_key != self._sent_servo:
            q = self.finger_q_of_servo(self.servo_angle)
            beta = cutter_angle(self.servo_angle, self.geometry)
            for link, torque in zip(FINGER_LINKS, self._finger_torque):
                c.setJointMotorControl2(
                    self.uid, link, c.POSITION_CONTROL, targetPosition=q, force=torque,
                    positionGain=0.3, velocityGain=1.0, maxVelocity=self._finger_speed,
                )
            c.setJointMotorControlArray(
                self.uid, BLADE_LINKS, c.POSITION_CONTROL, targetPositions=[beta, -beta], forces=[1.0, 1.0]
            )
            door = math.pi / 2.0 if self.trapdoor_open else 0.0
            c.setJointMotorControl2(self.uid, TRAPDOOR_LINK, c.POSITION_CONTROL, targetPosition=door, force=5.0)
            self._sent_servo = servo_key
        return [mount_position[k] + v[k] * dt for k in range(3)]

    @property
    def num_links(self) -> int:
        """Links of the multibody (its base is link -1)."""
        return self._num_links

    @property
    def velocity(self) -> np.ndarray:
        """[m/s] the mount's commanded (and followed) velocity."""
        return np.array(self._velocity)

    def finger_q_of_servo(self, phi: float) -> float:
        """Finger joint target q = theta(phi) - theta_0 [rad] (Eq. 1-3), from a table of
        ``finger_angle`` at 2001 servo angles (linear interpolation: < 1e-6 rad off)."""
        if phi <= 0.0:
            return 0.0
        return float(np.interp(phi, self._phi_table, self._q_table))

    def update_finger_torques(self, finger_q: np.ndarray) -> None:
        """Closing by the torsion springs, opening by the cable: pick each finger's torque limit."""
        q_target = self.finger_q_of_servo(self.servo_target)
        self._finger_torque = tuple(
            self.servo_spec.opening_torque if q_target > q + 1e-4 else self.servo_spec.closing_torque for q in finger_q
        )

    # ---------------------------------------------------------------- reading
    def joint_positions(self) -> np.ndarray:
        """Positions of all joints: the mount's as the gripper origin in the world [m],
        then fingers, trapdoor and blades [rad].  Bullet's own joint positions are kept in
        ``joint_q`` (a picture's gripper is set to them)."""
        states = self.client.getJointStates(self.uid, range(self._num_links))
        self.joint_q = [s[0] for s in states]
        q = np.array(self.joint_q)
        q[:3] += _MOUNT_ROOT_ARRAY
        return q

    def ir_rays(self, mount_position, finger_q, length: float, start_inset: float):
        """World-frame beam starts and ends [m] of the three IR sensors (1, 2, 3) as lists of
        [x, y, z], and their fingers' angles theta [rad].

        The sensor sits ``ir_mount_distance`` along its finger on the inner face;
        the beam is perpendicular to the finger, inward and down (paper Eq. 5, 11).
        Plain floats: this runs every env step.
        """
        g = self.geometry
        starts, ends, thetas = [], [], []
        mx, my, mz = np.asarray(mount_position, dtype=float).tolist()
        finger_q = np.asarray(finger_q, dtype=float).tolist()
        for k, (cos_az, sin_az) in enumerate(self._active_dirs):
            theta = g.closed_finger_angle + finger_q[2 * k]
            ct, st = math.cos(theta), math.sin(theta)
            horiz = g.joint_circle_radius - g.ir_mount_distance * ct - start_inset * st
            height = g.ir_mount_distance * st - start_inset * ct
            sx, sy, sz = mx + cos_az * horiz, my + sin_az * horiz, mz + height
            starts.append([sx, sy, sz])
            ends.append([sx - cos_az * st * length, sy - sin_az * st * length, sz - ct * length])
            thetas.append(theta)
        return starts, ends, thetas
