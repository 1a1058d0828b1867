"""A picture-only copy of the world, for envs that render, observe depth images or show the GUI.

PyBullet cannot rescale a visual shape (``unsupportedChangeScaling`` scales collision shapes
only), so the physics world's pooled bodies, which are rescaled every episode, cannot carry
their visuals.  And PyBullet 3.2.7 never frees a mesh shape, so building visual bodies at each
episode's sizes leaks about 300 kB a PickDense reset (measured; ``README.md``).

``RenderMirror`` keeps the pictures in a second Bullet client of its own (a DIRECT one, or for
``render_mode="human"`` Bullet's GUI window), which is never stepped: the ground, the gutter,
the punnet, a gripper, and visual-only bodies (no collision shape, no mass) for the berries and
leaves.  A berry's visual is built at its diameter rounded to ``VISUAL_DIAMETER_STEP`` (a leaf's
at its size rounded to ``VISUAL_LEAF_STEP``), once for each rounded size and colour, and reused
by every later episode that needs that size; unused ones are made fully transparent, which
Bullet's TinyRenderer skips (200 hidden berries cost 0.01 ms a 48 x 48 image that way, 9.8 ms
if only moved out of view: measured).  ``sync`` copies every pose and joint angle from the
physics world before a picture is taken (the joint angles as the world last read them).  The
physics world of an env with pictures is thus the same as one without (the same episodes), and
the pictures' memory stops growing once the sizes an env meets have all been built.
"""

from __future__ import annotations

from collections import defaultdict

from berry_env.sim.plant import LEAF_COLOR, RIPE_COLOR, UNRIPE_COLOR, berry_body_mesh

VISUAL_DIAMETER_STEP = 0.0005
"""[m] a berry's visual is built at its shoulder diameter rounded to this.  Ours: at most
0.25 mm off (1 % of a small berry), well under a pixel of the 48 x 48 depth image or the
render, and a few hundred sizes at most over the scene configs' ranges."""

VISUAL_LEAF_STEP = 0.001
"""[m] a leaf's visual is built at its size rounded to this.  Ours, as above."""

_HIDDEN = [0.0, 0.0, -50.0]
"""[m] where a visual body is built: far below the ground, outside every camera's view."""
_TRANSPARENT = [0.0, 0.0, 0.0, 0.0]
GROUND_COLOR = [0.45, 0.36, 0.25, 1.0]
GUTTER_COLOR = [0.9, 0.9, 0.9, 1.0]


class RenderMirror:
    """Visual-only copies of the bodies of a ``BerryWorld``, in ``client`` (a Bullet client
    of its own, never stepped)."""

    def __init__(self, client, ground_half, gutter_half, gutter_centre, make_gripper, materials) -> None:
        c = self.client = client
        self.materials = materials
        c.createMultiBody(0.0, -1, c.createVisualShape(c.GEOM_BOX, halfExtents=list(ground_half),
                                                         rgbaColor=GROUND_COLOR), [0, 0, -ground_half[2]])
        c.createMultiBody(0.0, -1, c.createVisualShape(c.GEOM_BOX, halfExtents=list(gutter_half),
                                                         rgbaColor=GUTTER_COLOR), list(gutter_centre))
        self.gripper_uid = make_gripper(c)
        self.punnet_uid = None
        self._visuals: dict[tuple, list[int]] = defaultdict(list)  # ("berry", ripe, size) or ("leaf", size)
        self._colours: dict[int, list[float]] = {}  # visual uid -> its colour when shown
        self._shown: set[int] = set()
        self._pairs: list[tuple[int, int]] = []  # (physics uid, visual uid)

    def add_punnet(self, make_punnet) -> None:
        """Build the punnet's visual once (``make_punnet(client)`` returns its uid)."""
        if self.punnet_uid is None:
            self.punnet_uid = make_punnet(self.client)

    def place(self, berries, leaves) -> None:
        """Show a visual for each placed berry (``BerryBody``) and leaf ((uid, constraint) with its
        ``LeafSpec`` in ``leaves``), hide the rest; poses follow at ``sync``."""
        c = self.client
        self._pairs = []
        taken: dict = defaultdict(int)  # visuals of each size used so far this episode
        for b in berries:
            key = ("berry", b.spec.ripe, int(round(b.spec.shoulder_diameter / VISUAL_DIAMETER_STEP)))
            self._pairs.append((b.uid, self._visual(key, taken)))
        for uid, spec in leaves:
            key = ("leaf", int(round(spec.size / VISUAL_LEAF_STEP)))
            self._pairs.append((uid, self._visual(key, taken)))
        shown = {vis for _, vis in self._pairs}
        for uid in self._shown - shown:
            c.changeVisualShape(uid, -1, rgbaColor=_TRANSPARENT)
        for uid in shown - self._shown:
            c.changeVisualShape(uid, -1, rgbaColor=self._colours[uid])
        self._shown = shown

    def _visual(self, key: tuple, taken: dict) -> int:
        """The next visual body of ``key`` not yet used this episode, built if there is none."""
        k = taken[key]
        taken[key] = k + 1
        bodies = self._visuals[key]
        if k == len(bodies):
            bodies.append(self._new_berry(*key[1:]) if key[0] == "berry" else self._new_leaf(*key[1:]))
        return bodies[k]

    def _new_berry(self, ripe: bool, steps: int) -> int:
        c = self.client
        verts, tris = berry_body_mesh(steps * VISUAL_DIAMETER_STEP)
        vis = c.createVisualShape(c.GEOM_MESH, vertices=verts.tolist(), indices=tris.tolist(), rgbaColor=_TRANSPARENT)
        uid = c.createMultiBody(0.0, -1, vis, _HIDDEN)
        self._colours[uid] = list(RIPE_COLOR if ripe else UNRIPE_COLOR)
        return uid

    def _new_leaf(self, steps: int) -> int:
        c = self.client
        size = steps * VISUAL_LEAF_STEP
        vis = c.createVisualShape(c.GEOM_BOX, halfExtents=[size / 2.0, 0.4 * size, self.materials.leaf_thickness / 2.0],
                                  rgbaColor=_TRANSPARENT)
        uid = c.createMultiBody(0.0, -1, vis, _HIDDEN)
        self._colours[uid] = list(LEAF_COLOR)
        return uid

    def sync(self, physics, gripper_q) -> None:
        """Copy the poses of the placed berries and leaves from the Bullet client ``physics``, and
        set the gripper's joints to ``gripper_q`` (its joint positions as Bullet last gave them)."""
        c = self.client
        get_pose = physics.getBasePositionAndOrientation
        for phys_uid, vis_uid in self._pairs:
            pos, orn = get_pose(phys_uid)
            c.resetBasePositionAndOrientation(vis_uid, pos, orn)
        for j, q in enumerate(gripper_q):
            c.resetJointState(self.gripper_uid, j, q)

    def body_count(self) -> int:
        """Bodies in the mirror (they stop growing once every size met has been built)."""
        return self.client.getNumBodies()
