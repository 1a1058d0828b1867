"""A learned approach handed over to the paper's alignment and cut once the berry is swallowed.

:class:`PaperHandover` runs a policy (a ``berry distill`` student) until the gripper's IR sensors
see the target swallowed, by the paper's controller's own test (``PaperController.swallowed``:
a valid section estimate at least ``swallow_fraction`` of the detected D_max, Sec. IV), with the
fingers open at least ``MIN_OPEN_SERVO``; from that step on the paper's controller acts: its two
PID loops centre the berry on the IR sensors (Eq. 10), it moves by the stem offset (Eq. 11-13)
and cuts.  The policy parts the cluster and swallows the berry, the part the paper's controller
fails at in dense clusters; the device's own sensors finish the pick.  Both read only what the
robot senses, so the pair is a student in the teacher-student sense.

A student's saved config asks for it with ``handover: paper`` or ``handover: paper_bottom_view``
(``agents.inference.registry.resolve_policy``; the policy option ``handover`` overrides it).
"""

from __future__ import annotations

import math

import numpy as np

from berry_env.observation import decode_observation

HANDOVERS = ("none", "paper", "paper_bottom_view")
"""The values of a student's ``handover`` setting: act alone; hand over to the paper's alignment and
cut (:class:`PaperHandover`); or the same with the stem move's D_max from the container camera,
the paper's bottom view of Fig. 11(b) (the controller's ``stem_d_max: bottom_view``; an
``obs_mode="cameras"`` student only)."""

HANDOVER_CONTROLLER = {"paper": {}, "paper_bottom_view": {"stem_d_max": "bottom_view"}}
"""The controller settings (``configs/baseline.yaml`` overrides) each hand-over runs with."""

MIN_OPEN_SERVO = math.radians(5.0)
"""[rad] 5 degrees: the servo angle below which no hand-over happens.  Ours, because there the
fingers open to a 6.8 mm radius (``servo_angle_for_opening``), below the 11 mm of the smallest
ripe berry of the Pick scenes (``ripe_diameter_mm`` 22-45), so no target can sit between them
and an IR estimate is of something else; set before any run of the hand-over."""


def check_handover(value, where: str) -> str:
    """``value`` if it is one of ``HANDOVERS``, else ValueError naming it and ``where`` it came from."""
    if value not in HANDOVERS:
        raise ValueError(f"{where}: handover must be one of {list(HANDOVERS)}, got {value!r}")
    return value


class PaperHandover:
    """``inner`` (SB3's ``predict`` on single observations, with ``reset()``) until the berry is
    swallowed, then ``controller`` (a ``PaperController``) from its alignment on; one env at a
    time, reset by ``reset()`` or ``episode_start``."""

    def __init__(self, inner, controller) -> None:
        self.inner = inner
        self.controller = controller
        self.handed_over = False

    def reset(self, index: int = 0) -> None:
        self.inner.reset()
        self.controller.reset(0)
        self.handed_over = False

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim != 1:
            raise ValueError(f"PaperHandover acts on one observation at a time, got shape {obs.shape}")
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        if not self.handed_over:
            action, _ = self.inner.predict(observation, deterministic=deterministic)
            if not self.should_hand_over(obs):
                return action, state
            self.handed_over = True
            self.controller.start_alignment(0)
        action, _ = self.controller.predict(observation)
        return action, state

    def should_hand_over(self, obs: np.ndarray) -> bool:
        """Whether the controller takes over at this observation: fingers open at least
        ``MIN_OPEN_SERVO`` and the target swallowed by the controller's test."""
        c = self.controller
        servo = decode_observation(obs, c.ir_spec, c.geometry)["servo_angle"]
        return servo >= MIN_OPEN_SERVO and c.swallowed(obs)


__all__ = ["HANDOVERS", "HANDOVER_CONTROLLER", "MIN_OPEN_SERVO", "PaperHandover", "check_handover"]
