"""A collision-only copy of the bodies that can hide a camera's target, for the sight lines of the
cameras' detection streams.

The physics world runs on Bullet's simple broadphase, which its determinism needs
(``BerryWorld``), and that broadphase hands every ray to the narrow phase of every body, whatever
the ray's filter mask (``python benchmarks/env_speed.py``, "A camera's sight line": 25-27 us a
stream's line in a PickDense scene, with the streams' mask and with a mask no body matches alike;
12-13 us in this copy).  A stream casts 16 lines an image, and each camera takes an image every
second step.  ``SightWorld`` holds copies of the gripper, the berry pool and the leaf pool (the
same collision shapes, built by the same functions, scaled as the physics world scales them for
each scene, with the same collision filters) in a Bullet client of its own with Bullet's default
broadphase, a dynamic AABB tree, which tests a ray only against the bodies whose boxes it passes.
It is never stepped: ``sync`` copies each placed body's pose and the gripper's joint positions
from the physics world (once per physics update, when a count asks for them), and the sight lines
are cast there.

The gripper's links stand where the physics world's do to the bit (they follow from the same joint
positions through the same kinematics); a berry's or a leaf's pose goes through PyBullet's
position-and-quaternion interface, as the physics world gives it.  A line's first hit is the same
body as in the physics world (``tests/test_sight_world.py`` compares both cameras' lines at every
step of random-motion episodes on the three Pick envs and of the shipped camera student's), and the
physics world is not touched: looking does not change what happens.
"""

from __future__ import annotations

from berry_env.sim.bullet import pybullet
from berry_env.sim.gripper_body import GripperBody
from berry_env.sim.plant import berry_scaling, create_berry_body, create_leaf_body, leaf_scaling, park_position


class SightWorld:
    """Copies of a ``BerryWorld``'s gripper and body pools in a Bullet client of their own, for
    casting sight lines (see the module docstring).  ``world`` is read, never changed."""

    def __init__(self, client, world, berry_pool, leaf_pool, filters: dict[int, tuple[int, int]],
                 gripper_filters: dict[int, tuple[int, int]], gripper_park, no_workspace) -> None:
        """``client``: a Bullet client of its own (DIRECT, Bullet's default broadphase), closed with
        this; ``berry_pool`` and ``leaf_pool``: the world's pooled bodies as (uid, size built at [m]);
        ``filters``: their collision (group, mask); ``gripper_filters``: the (group, mask) the world
        gives the gripper's links beyond those ``GripperBody`` sets; ``gripper_park`` [m] and
        ``no_workspace`` as the world builds its gripper with."""
        self.world = world
        c = self.client = client
        self.gripper = GripperBody(c, world.geometry, world.servo_spec, world.mount_spec, world.materials,
                                   gripper_park, *no_workspace, False)
        for link, (group, mask) in gripper_filters.items():
            c.setCollisionFilterGroupMask(self.gripper.uid, link, group, mask)
        self._original = {self.gripper.uid: world.gripper.uid}
        """The physics-world uid of each copy."""
        self._berry_pool, self._leaf_pool = [], []
        for pool, copies, create in ((berry_pool, self._berry_pool, lambda k, built: create_berry_body(c, k, built)),
                                     (leaf_pool, self._leaf_pool,
                                      lambda k, built: create_leaf_body(c, k, world.materials, built))):
            for k, (body, built) in enumerate(pool):
                copy = create(k, built)
                c.setCollisionFilterGroupMask(copy, -1, *filters[body])
                copies.append((copy, built))
                self._original[copy] = body
        self._scene = None
        self._version = None

    def _place(self) -> None:
        """Scale the copies for the world's scene as the world scaled its bodies (``berry_scaling``,
        ``leaf_scaling``), and put the unused ones back unscaled at their parking places."""
        c, w = self.client, self.world
        for row, pool, specs, scaling in ((0, self._berry_pool, w.scene.berries, berry_scaling),
                                          (1, self._leaf_pool, w.scene.leaves, leaf_scaling)):
            for k, (copy, built) in enumerate(pool):
                if k < len(specs):
                    c.unsupportedChangeScaling(copy, scaling(specs[k], built))
                else:
                    c.unsupportedChangeScaling(copy, [1.0, 1.0, 1.0])
                    c.resetBasePositionAndOrientation(copy, park_position(k, row), [0, 0, 0, 1])
        self._scene = w.scene

    def sync(self) -> None:
        """Bring the copies to the world's poses now (nothing to do if nothing moved since the
        last sync)."""
        w = self.world
        if w.scene is not self._scene:
            self._place()
            self._version = None
        if self._version == w.pose_version:
            return
        c, get_pose = self.client, w.client.getBasePositionAndOrientation
        for k, b in enumerate(w.berries):
            pos, orn = get_pose(b.uid)
            c.resetBasePositionAndOrientation(self._berry_pool[k][0], pos, orn)
        for k, (uid, _) in enumerate(w.leaves):
            pos, orn = get_pose(uid)
            c.resetBasePositionAndOrientation(self._leaf_pool[k][0], pos, orn)
        q = w.gripper.joint_q
        c.resetJointStatesMultiDof(self.gripper.uid, list(range(len(q))), [[v] for v in q])
        self._version = w.pose_version

    def first_hits(self, cam: list[float], pts: list[list[float]], mask: int) -> list[int]:
        """The physics-world uid of the first body each line from ``cam`` [m] to each of ``pts``
        [m] meets among the bodies whose filter group ``mask`` selects (-1: none)."""
        self.sync()
        hits = self.client.rayTestBatch([cam] * len(pts), pts, collisionFilterMask=mask)
        return [self._original.get(h[0], -1) for h in hits]

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pybullet.error:
            pass


__all__ = ["SightWorld"]
