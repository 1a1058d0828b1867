"""Sampling a scene (the target berry, its neighbours and leaves) from a scene config.

The layout is a table-top strawberry row as in the paper's polytunnel: the
gutter runs along world x with its underside at ``GUTTER_UNDERSIDE``; trusses
hang over its edge and every peduncle hangs from a point under it.  The
target's truss is above the world origin.  All randomness comes from the
generator passed in (the env's ``np_random``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from berry_env.berry.shape import BerryShape
from berry_env.sim.plant import BerrySpec, LeafSpec
from berry_env.units import deg, mm

GUTTER_UNDERSIDE = 0.92
"""[m] height of the gutter's underside above the ground.  Ours: a table-top
system at working height, as in the paper's polytunnel (Fig. 8)."""

GUTTER_DEPTH = 0.08
"""[m] height of the gutter box.  Ours."""

GUTTER_WIDTH = 0.25
"""[m] width of the gutter (world y from 0 to this).  Ours."""

_PLACEMENT_TRIES = 200  # rejection-sampling attempts per neighbour or leaf before giving up
_CANDIDATES_PER_DRAW = 20  # candidates tested at once (ours: most neighbours fit within 20 tries)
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


def _uniforms(rng: np.random.Generator, pair, n: int) -> np.ndarray:
    return rng.uniform(pair[0], pair[1], n) if pair[1] > pair[0] else np.full(n, float(pair[0]))


def _ripe_diameters(rng: np.random.Generator, cfg: dict, n: int) -> np.ndarray:
    """[m] n ripe shoulder diameters: normal(mean, std) truncated to the range, by rejection
    (acceptance > 90 % for the shipped values; the clipped mean after 1000 rounds)."""
    lo, hi = cfg["ripe_diameter_mm"]
    mean, std = cfg["ripe_diameter_mean_mm"], cfg["ripe_diameter_std_mm"]
    out = np.empty(0)
    for _ in range(1000):
        d = rng.normal(mean, std, n)
        out = np.concatenate([out, d[(d >= lo) & (d <= hi)]])
        if len(out) >= n:
            return mm(out[:n])
    return mm(np.concatenate([out, np.full(n - len(out), float(np.clip(mean, lo, hi)))]))


# the berry's profile is its shoulder diameter times fixed ratios (Table I): its two bounding
# spheres (below) scale with it
_UNIT = BerryShape(0.03)
_SHOULDER_DEPTH = _UNIT.shoulder_depth / 0.03
_LOWER_DEPTH = (_UNIT.top_length + 0.45 * _UNIT.cone_length) / 0.03
_LOWER_RADIUS = float(_UNIT.radius_at_depth(_LOWER_DEPTH * 0.03)) / 0.03 * 1.05
_SPHERE_DEPTHS = np.array([_SHOULDER_DEPTH, _LOWER_DEPTH])  # below the calyx, per m of diameter
_SPHERE_RADII = np.array([0.5, _LOWER_RADIUS])  # per m of diameter


def _tilted_axes(tilt: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """(n, 3) fruit axes (calyx -> tip) inclined by ``tilt`` towards ``azimuth`` [rad] (as
    ``_tilt_quaternion`` turns -z)."""
    return np.column_stack([-np.sin(tilt) * np.cos(azimuth), -np.sin(tilt) * np.sin(azimuth), -np.cos(tilt)])


@dataclass
class _Candidates:
    """n candidate berries as arrays (SI): what the overlap tests and ``BerrySpec`` need."""

    diameter: np.ndarray
    anchor: np.ndarray  # (n, 3)
    stem_length: np.ndarray
    stem_diameter: np.ndarray
    tilt: np.ndarray
    tilt_azimuth: np.ndarray

    def __post_init__(self) -> None:
        # two spheres covering each fruit at its start pose: (n, 2, 3) centres and (n, 2) radii [m]
        calyx = self.anchor.copy()
        calyx[:, 2] -= self.stem_length
        axis = _tilted_axes(self.tilt, self.tilt_azimuth)
        d = self.diameter[:, None]
        self.centres = calyx[:, None, :] + axis[:, None, :] * (d * _SPHERE_DEPTHS)[:, :, None]
        self.radii = d * _SPHERE_RADII

    def spec(self, i: int, ripe: bool) -> BerrySpec:
        return BerrySpec(
            shoulder_diameter=float(self.diameter[i]), ripe=ripe, anchor=tuple(float(v) for v in self.anchor[i]),
            stem_length=float(self.stem_length[i]), stem_diameter=float(self.stem_diameter[i]),
            tilt=float(self.tilt[i]), tilt_azimuth=float(self.tilt_azimuth[i]),
        )


def _candidates(rng, cfg, n: int, ripe: bool, x: np.ndarray, y: np.ndarray, calyx_z: np.ndarray | None) -> _Candidates:
    """n candidate berries hanging from (x, y, truss); ``calyx_z`` None draws the stem length."""
    d = _ripe_diameters(rng, cfg, n) if ripe else mm(_uniforms(rng, cfg["unripe_diameter_mm"], n))
    stem_len = mm(_uniforms(rng, cfg["stem_length_mm"], n)) if calyx_z is None else GUTTER_UNDERSIDE - calyx_z
    return _Candidates(
        diameter=d, anchor=np.column_stack([x, y, np.full(n, GUTTER_UNDERSIDE)]), stem_length=stem_len,
        stem_diameter=mm(_uniforms(rng, cfg["stem_diameter_mm"], n)),
        tilt=deg(_uniforms(rng, cfg["berry_tilt_deg"], n)), tilt_azimuth=rng.uniform(0.0, 2.0 * math.pi, n),
    )


class _Occupancy:
    """Bounding spheres and peduncles of the berries placed so far, for vectorised overlap tests."""

    def __init__(self) -> None:
        self.centres = np.zeros((0, 3))
        self.radii = np.zeros(0)
        self.stems = np.zeros((0, 4))  # x, y, calyx z, radius + clearance

    def add(self, cand: _Candidates, i: int) -> None:
        self.centres = np.vstack([self.centres, cand.centres[i]])
        self.radii = np.concatenate([self.radii, cand.radii[i]])
        top = cand.anchor[i]
        self.stems = np.vstack([self.stems, [top[0], top[1], top[2] - cand.stem_length[i],
                                             cand.stem_diameter[i] + _CLEARANCE]])

    def berries_fit(self, cand: _Candidates) -> np.ndarray:
        """Which candidates keep ``_CLEARANCE`` from every placed fruit and peduncle."""
        c, r = cand.centres, cand.radii  # (n, 2, 3), (n, 2)
        gap = np.linalg.norm(c[:, :, None, :] - self.centres[None, None], axis=-1)  # (n, 2, m)
        hit = np.any(gap < r[:, :, None] + self.radii[None, None] + _CLEARANCE, axis=(1, 2))
        # another berry's peduncle through this fruit
        horiz = np.hypot(c[:, :, None, 0] - self.stems[None, None, :, 0], c[:, :, None, 1] - self.stems[None, None, :, 1])
        hit |= np.any((c[:, :, None, 2] + r[:, :, None] > self.stems[None, None, :, 2])
                      & (horiz < r[:, :, None] + self.stems[None, None, :, 3]), axis=(1, 2))
        # this berry's peduncle through another fruit
        top = cand.anchor
        calyx_z = top[:, 2] - cand.stem_length
        horiz = np.hypot(self.centres[None, :, 0] - top[:, None, 0], self.centres[None, :, 1] - top[:, None, 1])
        hit |= np.any((self.centres[None, :, 2] + self.radii[None] > calyx_z[:, None])
                      & (horiz < self.radii[None] + cand.stem_diameter[:, None] + _CLEARANCE), axis=1)
        return ~hit

    def leaves_fit(self, centre: np.ndarray, size: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Which candidate leaves (centres (n, 3), sizes (n,), unit normals (n, 3)) cross no fruit and no peduncle."""
        half_diag = np.hypot(size / 2.0, 0.4 * size)
        off = self.centres[None] - centre[:, None]  # (n, m, 3)
        across = np.einsum("nmk,nk->nm", off, normal)
        along = np.linalg.norm(off - across[..., None] * normal[:, None], axis=-1)
        hit = np.any((np.abs(across) < self.radii[None] + _CLEARANCE) & (along < half_diag[:, None] + self.radii[None]),
                     axis=1)
        horiz = np.hypot(self.stems[None, :, 0] - centre[:, None, 0], self.stems[None, :, 1] - centre[:, None, 1])
        hit |= np.any((self.stems[None, :, 2] < (centre[:, 2] + half_diag)[:, None]) & (horiz < half_diag[:, None]),
                      axis=1)
        return ~hit


def _leaf_normals(euler: np.ndarray) -> np.ndarray:
    """(n, 3) plate normals (the rotated z axis) of roll-pitch-yaw angles ``euler`` (n, 3) [rad]."""
    r, p, y = euler[:, 0], euler[:, 1], euler[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.column_stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr])


def _sample_cluster(cfg: dict, rng: np.random.Generator, x0: float, occupied: _Occupancy):
    """One cluster: its target hanging at world x = ``x0``, the neighbours and leaves around it.

    Each neighbour and leaf is drawn by rejection, ``_CANDIDATES_PER_DRAW`` candidates at a time:
    the first that fits is taken; none fitting in ``_PLACEMENT_TRIES``, it is left out."""
    target = _candidates(rng, cfg, 1, True, np.array([x0]), np.zeros(1), None)
    berries = [target.spec(0, True)]
    occupied.add(target, 0)
    target_calyx_z = GUTTER_UNDERSIDE - target.stem_length[0]
    n_neighbours = int(rng.integers(cfg["neighbours"][0], cfg["neighbours"][1] + 1))
    min_stem = mm(cfg["stem_length_mm"][0]) * 0.5
    n = _CANDIDATES_PER_DRAW
    for _ in range(n_neighbours):
        ripe = bool(rng.random() >= cfg["unripe_fraction"])
        for _draw in range(_PLACEMENT_TRIES // n):
            dist = mm(_uniforms(rng, cfg["neighbour_distance_mm"], n))
            ang = rng.uniform(0.0, 2.0 * math.pi, n)
            calyx_z = target_calyx_z + mm(_uniforms(rng, cfg["neighbour_height_mm"], n))
            cand = _candidates(rng, cfg, n, ripe, x0 + dist * np.cos(ang), dist * np.sin(ang), calyx_z)
            ok = (GUTTER_UNDERSIDE - calyx_z >= min_stem) & occupied.berries_fit(cand)
            if ok.any():
                i = int(np.argmax(ok))
                berries.append(cand.spec(i, ripe))
                occupied.add(cand, i)
                break
    shoulder = target.centres[0, 0]
    leaves: list[LeafSpec] = []
    n_leaves = int(rng.integers(cfg["leaves"][0], cfg["leaves"][1] + 1))
    for _ in range(n_leaves):
        for _draw in range(_PLACEMENT_TRIES // n):
            dist = mm(_uniforms(rng, cfg["leaf_distance_mm"], n))
            ang = rng.uniform(0.0, 2.0 * math.pi, n)
            centre = np.column_stack([x0 + dist * np.cos(ang), dist * np.sin(ang),
                                      shoulder[2] + mm(_uniforms(rng, cfg["leaf_height_mm"], n))])
            size = mm(_uniforms(rng, cfg["leaf_size_mm"], n))
            euler = np.column_stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n),
                                     rng.uniform(0, math.pi, n)])
            ok = occupied.leaves_fit(centre, size, _leaf_normals(euler))
            for o in leaves:
                ok &= np.linalg.norm(centre - np.array(o.centre), axis=1) > 0.5 * (size + o.size)
            if ok.any():
                i = int(np.argmax(ok))
                leaves.append(LeafSpec(centre=tuple(float(v) for v in centre[i]), size=float(size[i]),
                                       euler=tuple(float(v) for v in euler[i])))
                break
    return berries, leaves


def scene_capacity(cfg: dict) -> tuple[int, int]:
    """The most (berries, leaves) a scene drawn from the validated config ``cfg`` can hold."""
    clusters = cfg["clusters"][1]
    return clusters * (1 + cfg["neighbours"][1]), clusters * cfg["leaves"][1]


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
