"""What happens to each berry in an episode: the damage rules and the container's bookkeeping.

``BerryRules`` watches a ``BerryWorld`` (``BerryWorld.observe``): after every 50 ms control
period it applies, in this order,

1. bruising: a berry's fruit pressed by gripper parts with a total normal force above the
   scene's ``bruise_force`` is damaged;
2. tearing: a hanging berry whose calyx is pulled more than ``MaterialSpec.stem_tear_stretch``
   farther from its truss point than its peduncle is long falls off its plant, damaged;
3. falls and where each released berry lies: in the container, the punnet or on the ground (a
   landing from higher than the scene's ``drop_height`` bruises it), or on the gripper; beyond the
   container's ``container_capacity`` the latest berries in it are crushed (the container holds
   7-12 berries, paper Sec. II).

and it records every release the world reports (a cut, with the stem left on the berry, or a
tear) and every fruit a closing blade crosses (damaged).  ``state`` holds the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class EpisodeState:
    """What has happened to each berry this episode (arrays indexed by berry)."""

    n: int
    damaged: np.ndarray = field(init=False)
    cut: np.ndarray = field(init=False)
    torn: np.ndarray = field(init=False)
    """off the plant without a cut: the peduncle tore (``MaterialSpec.stem_tear_stretch``)."""
    in_container: np.ndarray = field(init=False)
    on_ground: np.ndarray = field(init=False)
    landed: np.ndarray = field(init=False)
    in_punnet: np.ndarray = field(init=False)
    on_gripper: np.ndarray = field(init=False)
    """off the plant and touching the gripper outside its container (carried in or on the open
    fingers, say), and in none of the container, the punnet or the ground: updated every period."""
    container_order: list = field(init=False)
    """berries in the order they came off their plants (the container's fill order)."""
    release_height: np.ndarray = field(init=False)
    """[m] height of each released berry's centre where its current fall began."""
    stem_length_left: np.ndarray = field(init=False)
    """[m] peduncle left on each cut berry (NaN: not cut)."""
    max_press_force: np.ndarray = field(init=False)
    """[N] the largest total normal force of gripper parts on each berry's fruit so far."""
    damage_cause: list = field(init=False)

    def __post_init__(self) -> None:
        self.damaged = np.zeros(self.n, dtype=bool)
        self.cut = np.zeros(self.n, dtype=bool)
        self.torn = np.zeros(self.n, dtype=bool)
        self.in_container = np.zeros(self.n, dtype=bool)
        self.on_ground = np.zeros(self.n, dtype=bool)
        self.landed = np.zeros(self.n, dtype=bool)
        self.in_punnet = np.zeros(self.n, dtype=bool)
        self.on_gripper = np.zeros(self.n, dtype=bool)
        self.container_order: list[int] = []
        self.release_height = np.full(self.n, np.nan)
        self.stem_length_left = np.full(self.n, np.nan)
        self.max_press_force = np.zeros(self.n)
        self.damage_cause = [""] * self.n

    def damage(self, i: int, cause: str) -> None:
        """Mark berry i damaged by ``cause`` (the first cause is kept)."""
        if not self.damaged[i]:
            self.damaged[i] = True
            self.damage_cause[i] = cause


class BerryRules:
    """The damage and container rules of one episode of ``world`` (see the module docstring)."""

    def __init__(self, world) -> None:
        self.scene = world.scene
        self.stem_tear_stretch = world.materials.stem_tear_stretch
        self.state = EpisodeState(len(world.berries))

    # ------------------------------------------------------- world events
    def on_release(self, world, i: int, stem_left: float, torn: bool) -> None:
        """Berry i came off its plant: cut with ``stem_left`` [m] of peduncle, or ``torn``."""
        st = self.state
        if torn:
            st.torn[i] = True
        else:
            st.cut[i] = True
        st.container_order.append(i)
        st.stem_length_left[i] = stem_left
        calyx, axis = world.fruit_pose(i)
        st.release_height[i] = (calyx + axis * world.berries[i].spec.shape.length / 2.0)[2]

    def on_blade_contact(self, world, i: int) -> None:
        """A closing blade crossed berry i's fruit."""
        self.state.damage(i, "cut by the blade")

    def after_period(self, world) -> None:
        """Apply the rules after one control period (bruising, tearing, falls, in that order)."""
        self._check_press(world)
        self._check_stems(world)
        self._check_released(world)

    # --------------------------------------------------------------- rules
    def _check_press(self, world) -> None:
        force = world.gripper_press_forces()
        if force is None:
            return
        st = self.state
        st.max_press_force = np.maximum(st.max_press_force, force)
        bruised = (force > self.scene.bruise_force) & ~st.damaged
        for i in np.flatnonzero(bruised):
            st.damage(i, f"pressed with {force[i]:.2f} N")

    def _check_stems(self, world) -> None:
        stretch = world.peduncle_stretch()
        over = stretch > self.stem_tear_stretch
        if not over.any():
            return
        for i in np.flatnonzero(over):
            if world.berries[i].attached:
                world.release_berry(i, math.nan, torn=True)
                self.state.damage(i, f"peduncle torn (pulled {stretch[i] * 1e3:.0f} mm from the truss)")

    def _check_released(self, world) -> None:
        st = self.state
        off = st.cut | st.torn
        if not off.any():
            return
        pos = world.mount_position()
        g = world.geometry
        calyx_all, axis_all, _ = world.fruit_states()
        surfaces = ["ground"] + (["punnet"] if world.has_punnet else [])
        for i in np.flatnonzero(off):
            centre = calyx_all[i] + axis_all[i] * world.berries[i].spec.shape.length / 2.0
            rel = centre - pos
            was_in = st.in_container[i]
            st.in_container[i] = bool(
                math.hypot(rel[0], rel[1]) < g.container_radius and -g.container_height - 0.01 < rel[2] < 0.0
            )
            if was_in and not st.in_container[i]:
                st.release_height[i] = centre[2]  # a new fall starts (the trapdoor opened)
            st.in_punnet[i] = world.in_punnet(centre)
            if st.landed[i] and not (st.on_ground[i] or st.in_punnet[i] or st.in_container[i]):
                # it landed on the punnet's rim, or bounced out of the punnet: it may fall on,
                # and is counted (and judged by its whole drop) where it lands next
                if world.berry_touches(i, "ground"):
                    st.landed[i] = False
            if not st.landed[i] and not st.in_container[i]:
                for surface in surfaces:
                    if world.berry_touches(i, surface):
                        st.landed[i] = True
                        st.on_ground[i] = surface == "ground"
                        drop = st.release_height[i] - centre[2]
                        if drop > self.scene.drop_height:
                            st.damage(i, f"dropped {drop:.2f} m onto the {surface}")
                        break
            st.on_gripper[i] = bool(
                not (st.in_container[i] or st.in_punnet[i] or st.on_ground[i])
                and world.berry_touches(i, "gripper")
            )
        order = [i for i in st.container_order if st.in_container[i]]
        for i in order[self.scene.container_capacity:]:
            st.damage(i, "crushed in an overfull container")


__all__ = ["BerryRules", "EpisodeState"]
