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

from berry_env import portable_math as pm
from berry_env.berry.shape import BerryShape
from berry_env.sim.plant import BerrySpec, LeafSpec
from berry_env.sim.specs import StemSpec
from berry_env.units import MM_PER_M, deg, mm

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
    stem_spec: StemSpec = StemSpec()
    """The stem a picked berry may keep and still be shipped."""
    cluster_heads: tuple[int, ...] = (0,)
    """Index of each cluster's central berry."""


def _uniform(rng: np.random.Generator, pair) -> float:
    return float(rng.uniform(pair[0], pair[1])) if pair[1] > pair[0] else float(pair[0])


def _uniforms(rng: np.random.Generator, pair, n: int) -> np.ndarray:
    return rng.uniform(pair[0], pair[1], n) if pair[1] > pair[0] else np.full(n, float(pair[0]))


def _uniforms_mm(rng: np.random.Generator, pair_mm, n: int) -> np.ndarray:
    """[m] n uniform draws from the range ``pair_mm`` [mm] (as ``mm(_uniforms(...))``, without its
    checks: these run for every candidate of every draw)."""
    return _uniforms(rng, pair_mm, n) / MM_PER_M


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


def _distance(d: np.ndarray) -> np.ndarray:
    """[m] lengths of the vectors with components ``d[0]``, ``d[1]``, ``d[2]``, summed (x² + y²) + z²
    as ``np.linalg.norm(v, axis=-1)`` sums a last axis of three (so bit for bit the same), without
    its slow reduction over tiny rows."""
    sq = d * d
    return np.sqrt((sq[0] + sq[1]) + sq[2])


@dataclass
class _Candidates:
    """n candidate berries as arrays (SI): what the overlap tests and ``BerrySpec`` need.

    Each peduncle hangs straight down from (x, y, ``GUTTER_UNDERSIDE``) to the calyx at
    ``calyx[:, i]`` = (x, y, z); the fruit axis (calyx -> tip) is inclined by ``tilt`` towards
    ``tilt_azimuth`` [rad] (as ``_tilt_quaternion`` turns -z)."""

    diameter: np.ndarray
    calyx: np.ndarray  # (3, n)
    stem_length: np.ndarray
    stem_diameter: np.ndarray
    tilt: np.ndarray
    tilt_azimuth: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.diameter)
        # two spheres covering each fruit at its start pose, sphere j of candidate i in column j n + i
        # of rows x, y, z (the centre, at depth diameter * _SPHERE_DEPTHS below the calyx along the
        # fruit axis), radius, top (z + radius) [m]
        angles = np.concatenate([self.tilt, self.tilt_azimuth])  # one call each for cos and sin
        cos, sin = pm.cos(angles), pm.sin(angles)
        up_axis = np.empty((3, n))  # minus the fruit axis
        np.multiply(sin[:n], cos[n:], out=up_axis[0])
        np.multiply(sin[:n], sin[n:], out=up_axis[1])
        up_axis[2] = cos[:n]
        spheres = np.empty((5, 2, n))
        np.subtract(self.calyx[:, None], up_axis[:, None] * (_SPHERE_DEPTHS[:, None] * self.diameter), out=spheres[:3])
        np.multiply(_SPHERE_RADII[:, None], self.diameter, out=spheres[3])
        np.add(spheres[2], spheres[3], out=spheres[4])
        self.spheres = spheres.reshape(5, 2 * n)

    def spec(self, i: int, ripe: bool) -> BerrySpec:
        return BerrySpec(
            shoulder_diameter=float(self.diameter[i]), ripe=ripe,
            anchor=(float(self.calyx[0, i]), float(self.calyx[1, i]), GUTTER_UNDERSIDE),
            stem_length=float(self.stem_length[i]), stem_diameter=float(self.stem_diameter[i]),
            tilt=float(self.tilt[i]), tilt_azimuth=float(self.tilt_azimuth[i]),
        )


def _candidates(rng, cfg, n: int, ripe: bool, calyx: np.ndarray, calyx_z: np.ndarray | None) -> _Candidates:
    """n candidate berries hanging from (``calyx[0]``, ``calyx[1]``, truss) [m] with their calyx at
    ``calyx_z`` (None: at a drawn stem length); ``calyx[2]`` is overwritten with the calyx height
    the stem length gives."""
    d = _ripe_diameters(rng, cfg, n) if ripe else _uniforms_mm(rng, cfg["unripe_diameter_mm"], n)
    stem_len = _uniforms_mm(rng, cfg["stem_length_mm"], n) if calyx_z is None else GUTTER_UNDERSIDE - calyx_z
    np.subtract(GUTTER_UNDERSIDE, stem_len, out=calyx[2])
    return _Candidates(
        diameter=d, calyx=calyx, stem_length=stem_len,
        stem_diameter=_uniforms_mm(rng, cfg["stem_diameter_mm"], n),
        tilt=deg(_uniforms(rng, cfg["berry_tilt_deg"], n)), tilt_azimuth=rng.uniform(0.0, 2.0 * math.pi, n),
    )


class _Occupancy:
    """Bounding spheres and peduncles of the (at most ``capacity``) berries placed so far, for
    vectorised overlap tests: arrays allocated once and filled in order, berry b's two spheres
    in columns 2 b and 2 b + 1, its peduncle in column b."""

    def __init__(self, capacity: int) -> None:
        self.count = 0  # berries placed
        self.spheres = np.empty((5, 2 * capacity))  # rows x, y, z, radius, top (z + radius) [m]
        self.stems = np.empty((4, capacity))  # rows x, y, calyx z, radius + clearance [m]

    def add(self, cand: _Candidates, i: int) -> None:
        b = self.count
        self.spheres[:, 2 * b:2 * b + 2] = cand.spheres[:, i::len(cand.diameter)]
        self.stems[:3, b] = cand.calyx[:, i]
        self.stems[3, b] = cand.stem_diameter[i] + _CLEARANCE
        self.count = b + 1

    def berries_fit(self, cand: _Candidates) -> np.ndarray:
        """Which candidates keep ``_CLEARANCE`` from every placed fruit and peduncle."""
        m, n = self.count, len(cand.diameter)
        placed, stems, c = self.spheres[:, :2 * m, None], self.stems[:, :m, None], cand.spheres
        # (placed sphere, candidate sphere) pairs: (2m, 2n)
        hit = _distance(c[:3, None] - placed[:3]) < c[3] + placed[3] + _CLEARANCE
        # another berry's peduncle through this fruit: (m, 2n)
        d = c[:2, None] - stems[:2]
        hit[:m] |= (c[4] > stems[2]) & (pm.hypot(d[0], d[1]) < c[3] + stems[3])
        # this berry's peduncle through another fruit: (2m, n), marked on the candidate's first sphere
        d = placed[:2] - cand.calyx[:2, None]
        hit[:, :n] |= (placed[4] > cand.calyx[2]) & (pm.hypot(d[0], d[1]) < placed[3] + cand.stem_diameter + _CLEARANCE)
        return ~hit.reshape(2 * m, 2, n).any(axis=(0, 1))

    def leaves_fit(self, centre: np.ndarray, size: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Which candidate leaves (centres (3, n), sizes (n,), unit normals (n, 3)) cross no fruit and no peduncle."""
        m = self.count
        placed, stems = self.spheres[:, :2 * m], self.stems[:, :m]
        half_diag = pm.hypot(size / 2.0, 0.4 * size)[:, None]
        off = np.subtract(placed[:3].T, centre.T[:, None], order="C")  # (n, 2m, 3)
        across = pm.dot(off, normal[:, None, :])  # (n, 2m)
        off -= across[..., None] * normal[:, None]
        along = _distance(off.transpose(2, 0, 1))
        hit = (np.abs(across) < placed[3] + _CLEARANCE) & (along < half_diag + placed[3])
        horiz = pm.hypot(stems[0] - centre[0, :, None], stems[1] - centre[1, :, None])  # (n, m)
        hit[:, :m] |= (stems[2] < centre[2, :, None] + half_diag) & (horiz < half_diag)
        return ~hit.any(axis=1)


def _leaf_normals(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, 3) plate normals (the rotated z axis) of roll-pitch-yaw angles [rad]."""
    n = len(roll)
    angles = np.concatenate([roll, pitch, yaw])  # one call each for cos and sin
    cos, sin = pm.cos(angles), pm.sin(angles)
    cr, cp, cy = cos[:n], cos[n:2 * n], cos[2 * n:]
    sr, sp, sy = sin[:n], sin[n:2 * n], sin[2 * n:]
    normal = np.empty((len(roll), 3))
    np.add(cy * sp * cr, sy * sr, out=normal[:, 0])
    np.subtract(sy * sp * cr, cy * sr, out=normal[:, 1])
    np.multiply(cp, cr, out=normal[:, 2])
    return normal


def _points_around(x0: float, dist: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """(3, n) points [m]: x, y at horizontal distance ``dist`` from (x0, 0) towards ``ang`` [rad]; z left
    for the caller to fill."""
    out = np.empty((3, len(dist)))
    np.add(x0, dist * pm.cos(ang), out=out[0])
    np.multiply(dist, pm.sin(ang), out=out[1])
    return out


def _sample_cluster(cfg: dict, rng: np.random.Generator, x0: float, occupied: _Occupancy):
    """One cluster: its target hanging at world x = ``x0``, the neighbours and leaves around it.

    Each neighbour and leaf is drawn by rejection, ``_CANDIDATES_PER_DRAW`` candidates at a time:
    the first that fits is taken; none fitting in ``_PLACEMENT_TRIES``, it is left out."""
    target = _candidates(rng, cfg, 1, True, np.array([[x0], [0.0], [0.0]]), None)
    berries = [target.spec(0, True)]
    occupied.add(target, 0)
    target_calyx_z = target.calyx[2, 0]
    n_neighbours = int(rng.integers(cfg["neighbours"][0], cfg["neighbours"][1] + 1))
    min_stem = mm(cfg["stem_length_mm"][0]) * 0.5
    n = _CANDIDATES_PER_DRAW
    for _ in range(n_neighbours):
        ripe = bool(rng.random() >= cfg["unripe_fraction"])
        for _draw in range(_PLACEMENT_TRIES // n):
            dist = _uniforms_mm(rng, cfg["neighbour_distance_mm"], n)
            calyx = _points_around(x0, dist, rng.uniform(0.0, 2.0 * math.pi, n))
            calyx_z = target_calyx_z + _uniforms_mm(rng, cfg["neighbour_height_mm"], n)
            cand = _candidates(rng, cfg, n, ripe, calyx, calyx_z)
            ok = (cand.stem_length >= min_stem) & occupied.berries_fit(cand)
            i = int(ok.argmax())  # the first that fits, if any
            if ok[i]:
                berries.append(cand.spec(i, ripe))
                occupied.add(cand, i)
                break
    shoulder_z = target.spheres[2, 0]
    leaves: list[LeafSpec] = []
    n_leaves = int(rng.integers(cfg["leaves"][0], cfg["leaves"][1] + 1))
    leaf_centres = np.empty((3, n_leaves))  # [m] rows x, y, z of the leaves placed so far, and their sizes
    leaf_sizes = np.empty(n_leaves)
    for _ in range(n_leaves):
        for _draw in range(_PLACEMENT_TRIES // n):
            dist = _uniforms_mm(rng, cfg["leaf_distance_mm"], n)
            centre = _points_around(x0, dist, rng.uniform(0.0, 2.0 * math.pi, n))
            np.add(shoulder_z, _uniforms_mm(rng, cfg["leaf_height_mm"], n), out=centre[2])
            size = _uniforms_mm(rng, cfg["leaf_size_mm"], n)
            roll, pitch, yaw = rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n), rng.uniform(0, math.pi, n)
            ok = occupied.leaves_fit(centre, size, _leaf_normals(roll, pitch, yaw))
            placed = len(leaves)
            if placed:  # apart from the leaves placed so far
                gap = _distance(centre[:, :, None] - leaf_centres[:, None, :placed])  # (n, placed)
                ok &= (gap > 0.5 * (size[:, None] + leaf_sizes[:placed])).all(axis=1)
            i = int(ok.argmax())  # the first that fits, if any
            if ok[i]:
                leaf_centres[:, placed], leaf_sizes[placed] = centre[:, i], size[i]
                leaves.append(LeafSpec(centre=tuple(float(v) for v in centre[:, i]), size=float(size[i]),
                                       euler=(float(roll[i]), float(pitch[i]), float(yaw[i]))))
                break
    return berries, leaves


def scene_capacity(cfg: dict) -> tuple[int, int]:
    """The most (berries, leaves) a scene drawn from the validated config ``cfg`` can hold."""
    clusters = cfg["clusters"][1]
    return clusters * (1 + cfg["neighbours"][1]), clusters * cfg["leaves"][1]


def sample_scene(cfg: dict, rng: np.random.Generator) -> SceneSpec:
    """Draw one episode's scene from the validated scene config ``cfg``: ``clusters`` clusters
    along the row, ``cluster_spacing_mm`` apart, the first one's target at the world origin."""
    occupied = _Occupancy(scene_capacity(cfg)[0])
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
        stem_spec=StemSpec(mm(cfg["stem_spec_mm"][0]), mm(cfg["stem_spec_mm"][1])),
        cluster_heads=tuple(heads),
    )
