"""``berry_env/Pick*-v0``: pick one target berry with the cable-driven gripper.

Each episode starts with the gripper below the camera's detection of the
target, fingers closed.  It ends when the cut sequence has run (terminated) or
at the time limit (truncated, by the registered ``max_episode_steps``).

**Action** ``Box(-1, 1, (5,), float32)``:

0-2. mount velocity x, y, z in the world frame, as a fraction of
     ``MountSpec.search_speed`` (0.1 m/s); the mount follows it under its
     acceleration limit and stops at the workspace boundary;
3.   servo command: the finger opening's servo target, -1 = closed (phi = 0),
     +1 = fully open (phi = 28.3 deg, r = 40 mm); the servo moves at its speed limit;
4.   cut command: > 0.5 runs the device's close-fingers-then-cut sequence inside
     this step (fingers close, blades close and cut, blades open, the berry drops
     into the container); the episode then ends.

Finite actions outside [-1, 1] are clipped to it (5.0 acts exactly as 1.0).  An
action must be 5 real numbers: any float or integer dtype (or a list of Python
numbers) is accepted; another shape, NaN or Inf, and entries that are not real
numbers (bools, strings, complex, None, other objects) raise ValueError naming
the value, before anything in the env changes: the episode goes on as if that
step had not been called.

**Observation** (``obs_mode="default"``), ``Box(float32, (13,))``, only what the real
gripper and camera give (``berry_env.observation.STATE`` names each slice):

0-2.  the three filtered IR readings (sensors 1, 2, 3), ADC counts / full scale;
3.    the servo angle phi / phi_max (negative while the cutter runs);
4-6.  the gripper origin's displacement from the detected target (its shoulder
      centre), world frame, / 0.35 m;
7.    the detected shoulder diameter / 60 mm;
8-10. the mount's velocity / search speed (the arm knows it);
11.   1.0 once the cut sequence has run, else 0.0;
12.   elapsed time / time limit, saturating at 1.

``obs_mode="privileged"`` appends 20 values of simulator state (for critics and
debugging): the target's shoulder centre relative to the gripper (3, / 0.35 m),
its true diameter (/ 60 mm), the true beam distances (3, / 60 mm, 1 = nothing),
the 3 nearest other berries' shoulder centres relative to the gripper (9, / 0.35 m,
0 where absent), whether the target hangs, is inside the ring, is damaged, and
the number of other berries inside the ring / 10; all clipped to [-1, 1].
``obs_mode="depth"`` gives a Dict with the default vector under ``"state"`` and a
48 x 48 depth image from a camera in the container looking up through the
fingers under ``"depth"`` (uint8, 1 x 48 x 48, 0-255 for 0-0.3 m).
``obs_mode="camera"``, ``Box(float32, (19,))``, appends the platform camera's detection stream
(``berry_env.perception.camera_stream``; ``berry_env.observation.CAMERA``): the gripper's
displacement from the latest reported detection of the target (3, / 0.35 m), its detected
diameter (/ 60 mm), its hidden fraction and its age (/ 1 s, saturating at 1).  The first 13
values are the default observation, bit for bit.
``obs_mode="cameras"``, ``Box(float32, (25,))``, appends the same 6 values of the container
camera's stream after those (``ContainerCameraStream``; ``berry_env.observation.CONTAINER_CAMERA``:
0, 0, 0, 0, 1, 1 before its first detection).  The first 19 values are ``"camera"``'s, bit for bit.
"""

from __future__ import annotations

from berry_env.envs.base import OBS_MODES, BerryEnv
from berry_env.tasks.pick import PickTask


class BerryPickEnv(BerryEnv):
    """Pick the target berry of a scene: the spaces are the module docstring's, the reward and
    success ``berry_env.tasks.pick``'s."""

    task_class = PickTask
    default_scene = "pick_dense"
    obs_modes = OBS_MODES


__all__ = ["BerryPickEnv"]
