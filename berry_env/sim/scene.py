"""Sampling a scene (the target berry, its neighbours and leaves) from a scene config.

The layout is a table-top strawberry row as in the paper's polytunnel: the
gutter runs along world x with its underside at ``GUTTER_UNDERSIDE``; trusses
hang over its edge and every peduncle hangs from a point under it.  The
target's truss is above the world origin.  All randomness comes from the
generator passed in (the env's ``np_random``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from berry_env.berry.shape import BerryShape
from berry_env.sim.plant import BerrySpec, LeafSpec, _quat_rotate, _tilt_quaternion
from berry_env.units import deg, mm

GUTTER_UNDERSIDE = 0.92
"""[m] height of the gutter's underside above the ground.  Ours: a table-top
system at working height, as in the paper's polytunnel (Fig. 8)."""

GUTTER_DEPTH = 0.08
"""[m] height of the gutter box.  Ours."""

GUTTER_WIDTH = 0.25
"""[m] width of the gutter (world y from 0 to this).  Ours."""

_PLACEMENT_TRIES = 200  # rejection-sampling attempts per neighbour or leaf before giving up
_CLEARANCE = mm(3.0)  # [m] minimum gap between bodies at the start of an episode


@dataclass(frozen=True)
class SceneSpec:
    """Everything random about one episode's world, sampled once at reset (SI units)."""

    berries: tuple[BerrySpec, ...]
    """The target first, then its neighbours."""
    leaves: tuple[LeafSpec, ...]
    sunlight_mean: float
    sunlight_std: float
    sunlight_time_constant: float
    start_below: float
    target_offset: np.ndarray
    container_capacity: int
    bruise_force: float
    drop_height: float
    detection_sigma: float
    detection_occlusion_sigma: float
    diameter_sigma: float
    diameter_occlusion_sigma: float
    cluster_heads: tuple[int, ...] = (0,)
    """Index of each cluster's central berry."""


def _uniform(rng: np.random.Generator, pair) -> float:
    return float(rng.uniform(pair[0], pair[1])) if pair[1] > pair[0] else float(pair[0])


def _ripe_diameter(rng: np.random.Generator, cfg: dict) -> float:
    lo, hi = cfg["ripe_diameter_mm"]
    mean, std = cfg["ripe_diameter_mean_mm"], cfg["ripe_diameter_std_mm"]
    for _ in range(1000):  # truncated normal by rejection (acceptance > 90 % for the shipped values)
        d = rng.normal(mean, std)
        if lo <= d <= hi:
            return mm(d)
    return mm(float(np.clip(mean, lo, hi)))


@functools.lru_cache(maxsize=256)
def _spheres(spec: BerrySpec) -> list[tuple[np.ndarray, float]]:
    """Two bounding spheres (centre [m], radius [m]) covering the fruit at its start pose."""
    shape = BerryShape(spec.shoulder_diameter)
    calyx = np.array(spec.anchor) - np.array([0.0, 0.0, spec.stem_length])
    axis = _quat_rotate(_tilt_quaternion(spec.tilt, spec.tilt_azimuth), np.array([0.0, 0.0, -1.0]))
    lower_depth = shape.top_length + 0.45 * shape.cone_length
    return [
        (calyx + axis * shape.shoulder_depth, shape.shoulder_diameter / 2.0),
        (calyx + axis * lower_depth, float(shape.radius_at_depth(lower_depth)) * 1.05),
    ]


class _Occupancy:
    """Bounding spheres and peduncles of the berries placed so far, for vectorised overlap tests."""

    def __init__(self) -> None:
        self.centres = np.zeros((0, 3))
        self.radii = np.zeros(0)
        self.stems = np.zeros((0, 4))  # x, y, calyx z, radius + clearance

    def add(self, spec: BerrySpec) -> None:
        sph = _spheres(spec)
        self.centres = np.vstack([self.centres, [c for c, _ in sph]])
        self.radii = np.concatenate([self.radii, [r for _, r in sph]])
        top = spec.anchor
        self.stems = np.vstack([self.stems, [top[0], top[1], top[2] - spec.stem_length,
                                             spec.stem_diameter + _CLEARANCE]])

    def berry_fits(self, spec: BerrySpec) -> bool:
        sph = _spheres(spec)
        for c, r in sph:
            if np.any(np.linalg.norm(self.centres - c, axis=1) < self.radii + r + _CLEARANCE):
                return False
            # another berry's peduncle through this fruit
            horiz = np.hypot(self.stems[:, 0] - c[0], self.stems[:, 1] - c[1])
            if np.any((c[2] + r > self.stems[:, 2]) & (horiz < r + self.stems[:, 3])):
                return False
        # this berry's peduncle through another fruit
        top = spec.anchor
        calyx_z = top[2] - spec.stem_length
        horiz = np.hypot(self.centres[:, 0] - top[0], self.centres[:, 1] - top[1])
        return not np.any((self.centres[:, 2] + self.radii > calyx_z)
                          & (horiz < self.radii + spec.stem_diameter + _CLEARANCE))

    def leaf_fits(self, leaf: LeafSpec) -> bool:
        rot = _euler_to_matrix(leaf.euler)
        normal = rot[:, 2]
        centre = np.array(leaf.centre)
        half_diag = math.hypot(leaf.size / 2.0, 0.4 * leaf.size)
        off = self.centres - centre
        across = off @ normal
        along = np.linalg.norm(off - across[:, None] * normal, axis=1)
        if np.any((np.abs(across) < self.radii + _CLEARANCE) & (along < half_diag + self.radii)):
            return False
        horiz = np.hypot(self.stems[:, 0] - centre[0], self.stems[:, 1] - centre[1])
        return not np.any((self.stems[:, 2] < centre[2] + half_diag) & (horiz < half_diag))


def _euler_to_matrix(euler) -> np.ndarray:
    r, p, y = euler
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _sample_cluster(cfg: dict, rng: np.random.Generator, x0: float, occupied: _Occupancy):
    """One cluster: its target hanging at world x = ``x0``, the neighbours and leaves around it."""
    anchor_z = GUTTER_UNDERSIDE

    def berry(ripe: bool, x: float, y: float, calyx_z: float | None) -> BerrySpec:
        d = _ripe_diameter(rng, cfg) if ripe else mm(_uniform(rng, cfg["unripe_diameter_mm"]))
        stem_len = mm(_uniform(rng, cfg["stem_length_mm"])) if calyx_z is None else anchor_z - calyx_z
        return BerrySpec(
            shoulder_diameter=d,
            ripe=ripe,
            anchor=(x, y, anchor_z),
            stem_length=stem_len,
            stem_diameter=mm(_uniform(rng, cfg["stem_diameter_mm"])),
            tilt=deg(_uniform(rng, cfg["berry_tilt_deg"])),
            tilt_azimuth=float(rng.uniform(0.0, 2.0 * math.pi)),
        )

    target = berry(True, x0, 0.0, None)
    berries = [target]
    occupied.add(target)
    target_calyx_z = anchor_z - target.stem_length
    n_neighbours = int(rng.integers(cfg["neighbours"][0], cfg["neighbours"][1] + 1))
    min_stem = mm(cfg["stem_length_mm"][0]) * 0.5
    for _ in range(n_neighbours):
        ripe = bool(rng.random() >= cfg["unripe_fraction"])
        for _try in range(_PLACEMENT_TRIES):
            dist = mm(_uniform(rng, cfg["neighbour_distance_mm"]))
            ang = float(rng.uniform(0.0, 2.0 * math.pi))
            calyx_z = target_calyx_z + mm(_uniform(rng, cfg["neighbour_height_mm"]))
            if anchor_z - calyx_z < min_stem:
                continue
            cand = berry(ripe, x0 + dist * math.cos(ang), dist * math.sin(ang), calyx_z)
            if occupied.berry_fits(cand):
                berries.append(cand)
                occupied.add(cand)
                break
    shoulder = _spheres(target)[0][0]
    leaves: list[LeafSpec] = []
    n_leaves = int(rng.integers(cfg["leaves"][0], cfg["leaves"][1] + 1))
    for _ in range(n_leaves):
        for _try in range(_PLACEMENT_TRIES):
            dist = mm(_uniform(rng, cfg["leaf_distance_mm"]))
            ang = float(rng.uniform(0.0, 2.0 * math.pi))
            z = shoulder[2] + mm(_uniform(rng, cfg["leaf_height_mm"]))
            leaf = LeafSpec(
                centre=(x0 + dist * math.cos(ang), dist * math.sin(ang), z),
                size=mm(_uniform(rng, cfg["leaf_size_mm"])),
                euler=(float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.6, 0.6)), float(rng.uniform(0, math.pi))),
            )
            if occupied.leaf_fits(leaf) and all(
                np.linalg.norm(np.array(leaf.centre) - np.array(o.centre)) > 0.5 * (leaf.size + o.size) for o in leaves
            ):
                leaves.append(leaf)
                break
    return berries, leaves


def sample_scene(cfg: dict, rng: np.random.Generator) -> SceneSpec:
    """Draw one episode's scene from the validated scene config ``cfg``: ``clusters`` clusters
    along the row, ``cluster_spacing_mm`` apart, the first one's target at the world origin."""
    occupied = _Occupancy()
    berries: list[BerrySpec] = []
    leaves: list[LeafSpec] = []
    heads: list[int] = []
    n_clusters = int(rng.integers(cfg["clusters"][0], cfg["clusters"][1] + 1))
    x0 = 0.0
    for k in range(n_clusters):
        if k:
            x0 += mm(_uniform(rng, cfg["cluster_spacing_mm"]))
        heads.append(len(berries))
        b, lv = _sample_cluster(cfg, rng, x0, occupied)
        berries += b
        leaves += lv
    off_r = mm(_uniform(rng, cfg["target_offset_mm"]))
    off_a = float(rng.uniform(0.0, 2.0 * math.pi))
    return SceneSpec(
        berries=tuple(berries),
        leaves=tuple(leaves),
        sunlight_mean=_uniform(rng, cfg["sunlight"]),
        sunlight_std=cfg["sunlight_std"],
        sunlight_time_constant=cfg["sunlight_time_constant_s"],
        start_below=mm(_uniform(rng, cfg["start_below_mm"])),
        target_offset=np.array([off_r * math.cos(off_a), off_r * math.sin(off_a)]),
        container_capacity=cfg["container_capacity"],
        bruise_force=cfg["bruise_force_n"],
        drop_height=mm(cfg["drop_height_mm"]),
        detection_sigma=mm(cfg["detection_sigma_mm"]),
        detection_occlusion_sigma=mm(cfg["detection_occlusion_sigma_mm"]),
        diameter_sigma=mm(cfg["diameter_sigma_mm"]),
        diameter_occlusion_sigma=mm(cfg["diameter_occlusion_sigma_mm"]),
        cluster_heads=tuple(heads),
    )
