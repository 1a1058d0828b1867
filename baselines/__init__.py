"""The paper's analytic controller (IR localisation + PID alignment + stem-length control)."""

from baselines.paper_controller import PID, ControllerConfig, PaperController, Phase

__all__ = ["PID", "ControllerConfig", "PaperController", "Phase"]
