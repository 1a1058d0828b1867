"""Constants of the simulated world that are not part of the gripper's geometry (SI units).

One home for each: the servo, the arm mount, the simulation's time step, the
materials of berries, stems and leaves, and the damage thresholds.  Every
value says where it comes from (paper, datasheet, or "ours, because ...").
Scenario *ranges* (berry sizes, cluster sizes, sunlight, ...) live in the
YAML files under ``configs/scenes``; these are the fixed physical constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from berry_env.units import deg, mm


def _check_positive(obj, names) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class SimSpec:
    """Time stepping of the physics."""

    timestep: float = 1.0 / 120.0
    """[s] Bullet's physics step.  Ours: half Bullet's default rate; the stiffest
    parts (10 g fingers, the 2 g blade links with the inertia floor of
    ``MaterialSpec.min_link_inertia``, the berries on their force-limited peduncle
    joints) stay stable at it (``benchmarks/env_speed.py`` reports the fastest berry
    under random actions; ``tests/test_physics_fuzz.py`` bounds every speed and
    penetration), and it doubles the steps per second."""

    substeps: int = 6
    """[-] physics steps per env step: 6 x 1/120 s = 50 ms, the IR sampling period
    of the paper (Sec. IV-A), so one env step is one IR sample."""

    solver_iterations: int = 10
    """[-] Bullet's constraint-solver iterations.  Ours: Bullet's default of 50 costs
    more time for no change we could see in the berries' swing."""

    contact_breaking_threshold: float = 0.002
    """[m] Bullet's ``contactBreakingThreshold``: every body's bounding box is grown by it
    before the broadphase pairs bodies, so pairs closer than this get contact points
    before they touch.  Ours: 2 mm, sized to our 14-45 mm bodies, against Bullet's 20 mm
    default, at which nearly every berry, leaf and finger near the target is paired with
    every other: Bullet's step takes 25-45 % less time in PickDense (six paired runs in stop
    12, e.g. 347, 366 and 345 against 627, 528 and 508 us per env step; benchmarks/README.md).
    It needs ``contact_erp`` below: with Bullet's default ERP, fingers sank 11.5-12.9 mm into
    hanging berries at 2 mm (``tests/test_physics_fuzz.py``, bound 10.5 mm)."""

    contact_erp: float = 0.8
    """[-] Bullet's ``contactERP``: the share of a contact's penetration the solver takes
    out per physics step.  Ours, against Bullet's 0.2: at 0.2 a neighbour swallowed with the
    target and squeezed between the closing fingers stayed 12.4 mm inside a finger for 0.2 s
    at 0.12 N of contact force (the fingers close with 0.05 N m), over the fuzz test's 10.5 mm
    bound.  At 0.8 (still with the 20 mm threshold) that finger was 2.8 mm inside, and with
    the 2 mm threshold, over seeds 0-15 of every Pick scenario of
    ``tests/test_physics_fuzz.py``, the deepest a gripper part went into a hanging berry was
    6.1 mm (21.2 mm at 0.2 with the 20 mm threshold), with no berry faster than the speed
    bounds."""

    def __post_init__(self) -> None:
        _check_positive(self, ("timestep", "substeps", "solver_iterations", "contact_breaking_threshold", "contact_erp"))
        if self.contact_erp > 1.0:
            raise ValueError(f"SimSpec.contact_erp must be at most 1 (a share of the penetration), got {self.contact_erp!r}")

    @property
    def control_period(self) -> float:
        """[s] one env step."""
        return self.timestep * self.substeps


@dataclass(frozen=True)
class ServoSpec:
    """The one servo that drives fingers (phi > 0) and cutter (phi < 0)."""

    max_speed: float = deg(60.0) / 0.20
    """[rad/s] no-load speed.  Ours: 0.20 s/60 deg, a standard-size hobby servo
    (e.g. MG996R: 0.17-0.19 s/60 deg on its datasheet); the paper does not name it."""

    opening_torque: float = 0.6
    """[N m] torque at the finger joint while the cable opens it.  Ours: a fraction
    of the servo's ~1 N m stall torque through the cable."""

    closing_torque: float = 0.05
    """[N m] torque of the torsion springs that close a finger (paper, Sec. II: fingers
    close by torsion springs).  Ours: soft enough that a closing finger resting
    on a berry presses it with ~1 N at 50 mm, under the bruise threshold."""

    def __post_init__(self) -> None:
        _check_positive(self, ("max_speed", "opening_torque", "closing_torque"))


@dataclass(frozen=True)
class MountSpec:
    """The arm, abstracted as a mount moved in Cartesian space."""

    search_speed: float = 0.10
    """[m/s] the mount speed at action +-1 in the Pick envs (slow search, alignment
    and swallowing).  Ours: the paper lifts "slowly" while the IR sensors search."""

    travel_speed: float = 0.50
    """[m/s] fast travel between berries (Harvest).  Ours: well inside the 2.1 m/s
    of the paper's Mitsubishi RV-2AJ arm."""

    max_acceleration: float = 1.0
    """[m/s^2] per axis.  Ours: a gentle arm; reaches search speed in 0.1 s."""

    max_force: float = 200.0
    """[N] force the mount's joints may use to follow the commanded velocity (the
    arm is far stronger than anything in the canopy)."""

    mass: float = 0.45
    """[kg] moving mass of the gripper body.  Ours: a 3D-printed 110 x 130 x 178 mm
    device with two servos."""

    def __post_init__(self) -> None:
        _check_positive(self, ("search_speed", "travel_speed", "max_acceleration", "max_force", "mass"))


@dataclass(frozen=True)
class MaterialSpec:
    """Masses and contact properties of what hangs from the plant."""

    berry_density: float = 960.0
    """[kg/m^3] strawberry flesh.  Published values are 0.9-1.0 g/cm^3 (ripe fruit
    floats just below water's density); ours is the middle."""

    min_link_inertia: float = 1e-7
    """[kg m^2] floor on every principal inertia of small bodies and links (berries, leaves, the
    gripper's 2 g blades).  Ours: without it a 1 g link was unstable at a 1/240 s physics step
    (measured when the step was 1/240 s; the step is now ``SimSpec.timestep``, 1/120 s, and the
    fuzz test's bounds hold with it)."""

    leaf_mass: float = 0.003
    """[kg] a trifoliate leaflet.  Ours: ~3 g for a 60 mm leaflet."""

    leaf_thickness: float = mm(1.0)
    """[m] leaf blade thickness (collision).  Ours."""

    leaf_holding_force: float = 0.15
    """[N] largest force the petiole holds a leaf in place with (a fixed constraint
    with this maxForce): above it the leaf yields and swings back later.  Ours:
    five times the leaf's weight, so it stays put on its own but gives way to a
    finger."""

    stem_damping: float = 1.0
    """[1/s] Bullet's linear and angular damping of hanging berries (Featherstone bodies:
    a force m v (c + c |v|) against the motion): the peduncle's internal friction and the
    air.  Ours: a pushed berry comes to rest within a few swings (a few seconds)."""

    friction: float = 0.6
    """[-] Coulomb friction of berry skin on PLA and on leaves.  Ours."""

    stem_holding_force: float = 2.0
    """[N] the most the peduncle's ball joint pulls or pushes a berry with (the point-to-point
    constraint's force limit): beyond it the joint gives, as a real peduncle bends when a berry
    is pushed up and stretches before it tears when it is pulled.  Ours: eight times the weight
    of the largest berry (45 mm, 25 g), so a berry hangs and swings as on a rigid stem, while a
    berry wedged against the gripper gives way instead of being pushed into it."""

    stem_tear_stretch: float = mm(25.0)
    """[m] a hanging berry whose calyx is pulled this much farther from its truss point than its
    peduncle is long tears off: it falls, damaged.  The peduncle is a rigid rod on a ball joint,
    so a berry dragged along by the gripper harder than the joint holds (a light berry wedged
    between two fingers, say) stretches it: Bullet's solver lets the joint give.  A berry pushed
    *towards* its truss is not torn: a real peduncle bends under compression.  Ours: above the
    18 mm such stretches reach in 20 of the paper controller's PickDense episodes (measured),
    half the 50 mm shortest peduncle."""

    landing_stiffness: float = 1000.0
    """[N/m] contact stiffness of the ground and the punnet, where released berries land (Bullet's
    ``contactStiffness``, with ``landing_damping``).  Ours: soil, mulch and a punnet of berries give
    way; at 1000 N/m the heaviest berry's weight (25 g) sinks it 0.25 mm.  Bullet's default rigid
    contact instead pushes a landing berry out of its penetration at ``SimSpec.contact_erp`` x depth
    per physics step, which throws it up again although Bullet's restitution is 0: with that contact
    (and falls judged once per env step), ``python benchmarks/physics_fuzz.py --seeds 16`` found a
    torn berry counted nowhere for 0.95 s of the 1.05 s the fuzz test allows in flight (seed 12 of
    ``full_speed_into_cluster`` on PickDense-v0), bouncing on the ground; with this one the longest
    flight over the 16 seeds is 0.55 s."""

    landing_damping: float = 40.0
    """[N s/m] contact damping of the ground and the punnet.  Ours: four times the critical damping
    2 sqrt(k m) of the heaviest berry (25 g) on ``landing_stiffness``, so that no berry rebounds
    (overdamped)."""

    def __post_init__(self) -> None:
        _check_positive(
            self,
            ("berry_density", "min_link_inertia", "leaf_mass", "leaf_thickness",
             "leaf_holding_force", "stem_damping", "friction", "stem_holding_force", "stem_tear_stretch",
             "landing_stiffness", "landing_damping"),
        )


@dataclass(frozen=True)
class DamageSpec:
    """When a berry counts as damaged (overridable from the scene config)."""

    bruise_force: float = 2.5
    """[N] total normal force from gripper parts above which a berry is bruised.
    Ours: ripe strawberries show skin damage from static loads of a few newtons
    (flesh firmness of ripe fruit is of order 2-5 N in puncture tests), and soft-
    fruit grippers are force-limited to about that; no measurement for this
    variety exists in the paper."""

    drop_height: float = 0.20
    """[m] a free fall from higher than this onto a hard surface (the ground or the
    punnet's bottom) bruises.  Ours: drop tests on strawberries show bruising from
    a few tens of cm onto hard surfaces; the container's sponge and inclined board
    (paper, Sec. II) make falls into the container harmless."""

    def __post_init__(self) -> None:
        _check_positive(self, ("bruise_force", "drop_height"))


@dataclass(frozen=True)
class StemSpec:
    """The stem a picked berry may keep and still be shipped: ``low`` to ``high`` [m] (overridable
    from the scene config, ``stem_spec_mm``).

    [5, 15] mm: ours, the paper's preset 10 mm plus or minus 5 mm.  The device cuts at a preset
    10 mm and leaves 10.13 +/- 2.64 mm on isolated berries (Fig. 12; Sec. III-C: with too large a z
    error "the gripper will either cut the body of the strawberry or too long stem"), so 5 mm is
    about two of its standard deviations: the band its own stem control keeps about 95 % of its
    isolated picks in.  No grading standard gives a length: the UNECE standard for strawberries
    (FFV-35) asks only that the calyx, and the stalk where there is one, be fresh and green.  A
    shorter stem puts the cut at the calyx; a longer one can pierce the other berries of a
    punnet.  Set before any policy was trained or selected for it."""

    low: float = 0.005
    high: float = 0.015

    def __post_init__(self) -> None:
        if not 0.0 <= self.low <= self.high:
            raise ValueError(f"stem spec [{self.low!r}, {self.high!r}] m must have 0 <= low <= high")

    def error(self, stem: float) -> float:
        """[m] how far ``stem`` [m] lies outside the spec: 0 inside it, ``stem - low`` (< 0) below
        it, ``stem - high`` (> 0) above it."""
        return stem - self.low if stem < self.low else stem - self.high if stem > self.high else 0.0


def spec_from_dict(cls, values: dict | None, where: str):
    """Build a spec dataclass from a dict, naming any unknown key and the valid ones."""
    values = dict(values or {})
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {where}; valid keys: {valid}")
    return cls(**values)
