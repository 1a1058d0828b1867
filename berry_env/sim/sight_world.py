"""The cameras' sight lines: ``count_blocked_lines`` counts those of a camera's view of a berry
that another body blocks, cast in the physics world itself (only near the bodies in the way) or,
for the cameras' detection streams, in ``SightWorld``, a collision-only copy of the bodies that
can hide a camera's target.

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

import numpy as np

from berry_env import portable_math as pm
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

    def count_first_hits_not_target(self, index: int, cam: np.ndarray, pts: np.ndarray, mask: int) -> int:
        """How many of the sight lines from ``cam`` [m] to ``pts`` [m] first meet a body other than
        berry ``index`` among the bodies whose filter group ``mask`` selects (every line cast here,
        no collision filter changed)."""
        target = self.world.berries[index].uid
        hits = self.first_hits(cam.tolist(), pts.tolist(), mask)
        return sum(1 for h in hits if h not in (-1, target))

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pybullet.error:
            pass


def count_blocked_lines(world, index: int, cam: np.ndarray, pts: np.ndarray, gripper_placed: bool,
                        bounding: tuple, filters: dict, sight: SightWorld | None = None) -> int:
    """How many of the sight lines from ``cam`` [m] to ``pts`` [m] (points inside berry ``index``,
    halfway to its axis; ``berry_env.perception.camera.sight_lines``) are blocked by another body
    of the ``BerryWorld`` ``world`` (the gripper too, if ``gripper_placed``).  ``bounding``: every
    berry's length and bounding radius and every leaf's bounding radius [m]; ``filters``: each
    pooled body's own collision (group, mask).

    No body overlaps the target, so a line is blocked exactly when it meets a body other than
    the target.  Only the lines that pass through some other fruit's or leaf's bounding sphere
    are cast, and only against those bodies (and the gripper, if placed and in the way of some
    line): Bullet's simple broadphase, which determinism needs, tests every ray against every
    body (a ray that meets a hull costs 10-30 us, one that misses ~1 us, measured), so the rest
    are left out of the test by their collision filter group for these rays.  Ground and gutter
    are never in the way.

    With ``sight`` (the world's ``SightWorld``): change no body's collision filter, and count a line
    as blocked when the first body it meets is not the target.  A filter change takes the body out of Bullet's
    collision world and puts it back, which drops its contact points (and the solver's warm
    start with them) and reorders the solver's work: the physics that follows differs in its
    last bits.  Detections during an episode (the camera stream) use this, so looking does
    not change what happens.  The lines are then cast in ``sight``, a copy of
    the gripper and the body pools kept in a Bullet client of its own with a dynamic-AABB-tree
    broadphase (see the module docstring): the physics world's simple broadphase runs every
    ray's narrow phase against every body whatever the ray's mask (``python
    benchmarks/env_speed.py``, "A camera's sight line"), the tree only against the bodies whose
    boxes the ray passes.  Every line is cast: a line that meets no other body finds the target
    or nothing (a clear line either way)."""
    # imported here: berry_env.sim.world imports this module
    from berry_env.sim.world import COLLIDE_ALL, COLLIDE_DEFAULT, COLLIDE_FRUIT, COLLIDE_LEAF
    if sight is not None:
        return sight.count_first_hits_not_target(
            index, cam, pts, COLLIDE_FRUIT | COLLIDE_LEAF | (COLLIDE_DEFAULT if gripper_placed else 0))
    c = world.client
    calyx, axis, _ = world.fruit_states()
    others = [i for i in range(len(world.berries)) if i != index]
    uids = [world.berries[i].uid for i in others] + [uid for uid, _ in world.leaves]
    lengths, berry_radii, leaf_radii = bounding
    centres = [calyx[others] + axis[others] * (lengths[others] / 2.0)[:, None]] if others else []
    if world.leaves:
        centres.append(np.array([c.getBasePositionAndOrientation(uid)[0] for uid, _ in world.leaves]))
    centres = np.concatenate(centres) if centres else np.zeros((0, 3))
    radii = np.concatenate([berry_radii[others], leaf_radii])
    seg = pts - cam  # (n, 3)
    rel = centres - cam  # (m, 3)
    t = np.clip(pm.dot(seg[:, None, :], rel[None, :, :]) / pm.dot(seg, seg)[:, None], 0.0, 1.0)  # (n, m)
    gap = cam + t[:, :, None] * seg[:, None, :] - centres[None]
    meets = pm.dot(gap, gap) < radii[None] ** 2
    rays = meets.any(axis=1)
    gripper_in_way = False
    if gripper_placed:  # the gripper's bounding box, from Bullet, against each line (slab test)
        gripper = world.gripper
        boxes = np.array([c.getAABB(gripper.uid, link) for link in range(-1, gripper.num_links)])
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
    left_out = [world.berries[index].uid] + [u for u, needed in zip(uids, meets.any(axis=0)) if not needed]
    mask = COLLIDE_FRUIT | COLLIDE_LEAF | (COLLIDE_DEFAULT if gripper_in_way else 0)
    n = int(rays.sum())
    try:
        for uid in left_out:
            c.setCollisionFilterGroupMask(uid, -1, 0, COLLIDE_ALL)
        hits = c.rayTestBatch([cam.tolist()] * n, pts[rays].tolist(), collisionFilterMask=mask)
    finally:  # each body's own filter back before anything else runs
        for uid in left_out:
            c.setCollisionFilterGroupMask(uid, -1, *filters[uid])
    return sum(1 for h in hits if h[0] != -1)


__all__ = ["SightWorld", "count_blocked_lines"]
