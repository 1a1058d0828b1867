"""``berry_env/Harvest-v0``: continuous picking of every ripe berry of a row section (paper Fig. 13).

The row holds 3-4 clusters (``configs/scenes/harvest.yaml``); every ripe berry
is a target, detected by the camera at the start.  The gripper starts below the
first; after each cut sequence the next target becomes current (whether the
cut succeeded or not).  Picked berries stay in the container until it is
emptied through the trapdoor over the punnet.  The episode ends (terminated)
once every target has been tried and the container has been emptied, or at the
time limit (truncated: 1800 steps, 90 s).

**Action** ``Box(-1, 1, (7,))``: the five Pick actions, then

5. travel: > 0.5 moves the mount at ``MountSpec.travel_speed`` (0.5 m/s) for this
   step instead of the search speed;
6. empty: > 0.5 runs, inside this step, the emptying sequence: move down and over
   the punnet at travel speed, open the trapdoor for 1 s, close it.

As in Pick, finite actions outside [-1, 1] are clipped to it, and an action that is
not 7 finite real numbers raises ValueError naming it without changing the episode.

**Observation** ``Box(float32, (15,))``: the 13 Pick values, relative to the current
target's detection (the punnet's drop point once all targets are done), then the
container's fill (berries / capacity) and the fraction of targets still to pick.

**info** adds ``berries_picked`` (targets cut), ``in_punnet`` (targets in the punnet),
``targets`` (how many), ``picking_time_s`` (the paper's "picking only" time: the
time spent on targets, without the emptying trips) and ``empty_time_s``.
``is_success``: every target in the punnet, nothing damaged, no unripe berry taken.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from berry_env import config as cfgmod
from berry_env import portable_math as pm
from berry_env.envs.pick_env import CUT_THRESHOLD, DEFAULT_OBS_SIZE, BerryPickEnv
from berry_env.sim.scene import sample_scene, scene_capacity
from berry_env.sim.world import PUNNET_CENTRE, Detection

HARVEST_OBS_SIZE = DEFAULT_OBS_SIZE + 2
HARVEST_TIME_LIMIT_S = 90.0
"""[s] time limit of a Harvest episode (1800 steps)."""

EMPTY_OPEN_TIME = 1.0
"""[s] the trapdoor stays open this long over the punnet.  Ours."""

EMPTY_CLEARANCE = 0.04
"""[m] height of the container's bottom over the punnet's rim while emptying.  Ours."""


class HarvestEnv(BerryPickEnv):
    """Pick every ripe berry of a row section and empty the container into the punnet."""

    def __init__(self, render_mode=None, obs_mode="default", reward_type="dense", scene="harvest", **kwargs):
        if obs_mode != "default":
            raise ValueError(f"obs_mode={obs_mode!r}: Harvest-v0 supports only obs_mode='default'")
        super().__init__(render_mode=render_mode, obs_mode=obs_mode, reward_type=reward_type, scene=scene, **kwargs)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)
        base = self.observation_space
        self.observation_space = spaces.Box(
            np.concatenate([base.low, [0.0, 0.0]]).astype(np.float32),
            np.concatenate([base.high, [2.0, 1.0]]).astype(np.float32), dtype=np.float32,
        )

    # ------------------------------------------------------------------ API
    def reset(self, *, seed=None, options=None):
        # options first: a rejected reset leaves the env (its RNG and the episode under way) as it was
        episode_cfg = cfgmod.merged(self.scene_config, options, cfgmod.SCENE_SCHEMA, "reset(options=...)")
        gym.Env.reset(self, seed=seed)
        scene = sample_scene(episode_cfg, self.np_random)
        w = self.world
        first = w.reset(scene, self.np_random, punnet=True, capacity=scene_capacity(episode_cfg))
        ripe = [i for i, b in enumerate(w.berries) if b.spec.ripe]
        rest = sorted((i for i in ripe if i != 0), key=lambda i: w.berries[i].spec.anchor[0])
        self.targets = [0] + rest
        self.detections = {0: first}
        for i in rest:
            self.detections[i] = w.detect(self.np_random, i)
        self.current = 0
        self.detection = first
        lo = np.array([PUNNET_CENTRE[0] - 0.1, -0.25, 0.45])
        hi = np.array([max(w.berries[i].spec.anchor[0] for i in self.targets) + 0.15, 0.25, 0.95])
        w.gripper.workspace_low, w.gripper.workspace_high = lo, hi
        self._cut_done = False
        self._episode_over = False
        self._last_damaged = 0
        self._last_punnet = 0
        self.picking_time = 0.0
        self.empty_time = 0.0
        self._ir_counts, self._ir_dist, _ = w.ir_sample(self.np_random)
        return self._harvest_obs(), self._harvest_info()

    def step(self, action):
        if self._episode_over:
            raise RuntimeError("the episode has ended (or reset() was never called): call reset() before step()")
        a = self._validate_action(action)
        w = self.world
        t0 = w.sim_time
        if a[6] > CUT_THRESHOLD:
            self._run_empty_sequence()
            self.empty_time += w.sim_time - t0
        elif a[4] > CUT_THRESHOLD and self.current < len(self.targets):
            self._run_cut_sequence()
            self.picking_time += w.sim_time - t0
            self.current += 1
            if self.current < len(self.targets):
                self.detection = self.detections[self.targets[self.current]]
        else:
            speed = self.mount_spec.travel_speed if a[5] > CUT_THRESHOLD else self.mount_spec.search_speed
            w.gripper.command(a[:3] * speed, (a[3] + 1.0) / 2.0 * self.geometry.max_servo_angle)
            w.step(1)
            if self.current < len(self.targets):
                self.picking_time += w.sim_time - t0
        self._ir_counts, self._ir_dist, _ = w.ir_sample(self.np_random)
        info = self._harvest_info()
        done = self.current >= len(self.targets) and not w.state.in_container.any()
        damaged_now = len(info["damaged"])
        reward = 0.0
        if self.sparse:
            reward = 1.0 if (done and info["is_success"]) else 0.0
        else:
            reward = (self.weights.success_weight * (info["in_punnet"] - self._last_punnet)
                      - self.weights.damage_weight * (damaged_now - self._last_damaged)
                      - self.weights.time_weight)
        self._last_punnet = info["in_punnet"]
        self._last_damaged = damaged_now
        info["reward_harvest"] = float(reward)
        self._episode_over = done
        return self._harvest_obs(), float(reward), bool(done), False, info

    # -------------------------------------------------------------- internals
    def drop_point(self) -> np.ndarray:
        """[m] the gripper origin's position for emptying over the punnet."""
        g = self.geometry
        return np.array([PUNNET_CENTRE[0], PUNNET_CENTRE[1],
                         PUNNET_CENTRE[2] + 0.05 + EMPTY_CLEARANCE + g.container_height])

    def _run_empty_sequence(self) -> None:
        """Down and over the punnet at travel speed, trapdoor open for 1 s, closed again."""
        w = self.world
        target = self.drop_point()
        for stage in ("down", "over"):
            for _ in range(400):
                pos = w.mount_position()
                goal = np.array([pos[0], pos[1], target[2]]) if stage == "down" else target
                err = goal - pos
                if pm.norm(err) < 0.003 and pm.norm(w.gripper.velocity) < 0.02:
                    break
                v = np.clip(err * 4.0, -self.mount_spec.travel_speed, self.mount_spec.travel_speed)
                w.gripper.command(v, 0.0)
                w.step(1)
        w.gripper.command(np.zeros(3), 0.0)
        w.gripper.trapdoor_open = True
        w.step(int(round(EMPTY_OPEN_TIME / self.dt)))
        w.gripper.trapdoor_open = False
        w.step(6)

    def _harvest_obs(self) -> np.ndarray:
        if self.current >= len(self.targets):
            self.detection = Detection(self.drop_point(), self.detection.shoulder_diameter, 0.0)
        obs = self._observation()
        fill = float(self.world.state.in_container.sum()) / max(self.world.scene.container_capacity, 1)
        remaining = (len(self.targets) - self.current) / max(len(self.targets), 1)
        obs[12] = min(self.world.sim_time / HARVEST_TIME_LIMIT_S, 1.0)
        return np.concatenate([obs, [min(fill, 2.0), remaining]]).astype(np.float32)

    def _harvest_info(self) -> dict:
        st = self.world.state
        targets = np.array(self.targets, dtype=int)
        unripe = np.array([not b.spec.ripe for b in self.world.berries])
        wrong = np.flatnonzero(unripe & (st.cut | st.torn | st.in_container | st.in_punnet))
        stems = st.stem_length_left[targets][st.cut[targets]]
        picked = int(st.cut[targets].sum())
        in_punnet = int(st.in_punnet[targets].sum())
        return {
            "is_success": bool(in_punnet == len(targets) and not st.damaged.any() and wrong.size == 0),
            "target_cut": bool(picked == len(targets)),
            "target_in_container": bool(in_punnet == len(targets)),
            "damaged": tuple(int(i) for i in np.flatnonzero(st.damaged)),
            "wrong_berries": tuple(int(i) for i in wrong),
            "stem_length_mm": float(np.mean(stems) * 1000.0) if stems.size else None,
            "sim_time_s": float(self.world.sim_time),
            "targets": len(targets),
            "berries_picked": picked,
            "in_punnet": in_punnet,
            "current_target": int(self.current),
            "picking_time_s": float(self.picking_time),
            "empty_time_s": float(self.empty_time),
            "detection_occlusion": float(np.mean([d.occlusion for d in self.detections.values()])),
        }
