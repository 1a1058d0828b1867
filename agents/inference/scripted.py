"""The scripted policies that are always there by name: the paper's controller (``baseline``; on
``Harvest-v0`` the Harvest controller), the controller on the platform camera's stream
(``baseline-camera``) and on both cameras (``baseline-cameras``), uniform random actions (``random``) and the privileged oracle (``oracle``).
Each is a factory ``factory(env, **options)`` that ``agents.inference.registry`` names."""

from __future__ import annotations


def require_obs_mode(env, policy: str, mode: str) -> None:
    """ValueError naming ``policy`` and both modes unless ``env`` is a Pick env on ``obs_mode=mode``."""
    have = getattr(env.unwrapped, "obs_mode", None)
    if have != mode:
        raise ValueError(f"policy {policy!r} needs a Pick env with obs_mode={mode!r}, got obs_mode={have!r}")


class RandomPolicy:
    """Uniform random actions from the env's action space, seeded per episode."""

    def __init__(self, env) -> None:
        self.env = env

    def seed(self, seed: int) -> None:
        self.env.action_space.seed(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.env.action_space.sample(), state


class HarvestBaseline:
    """The Harvest controller, rebuilt each episode with that episode's container capacity."""

    def __init__(self, inner, controller_overrides: dict | None = None) -> None:
        self.inner = inner
        self.overrides = controller_overrides or {}
        self.ctl = None

    def reset(self, index: int = 0) -> None:
        self.ctl = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        from baselines import ControllerConfig
        from baselines.harvest_controller import HarvestController

        if self.ctl is None:
            w = self.inner.world
            self.ctl = HarvestController(ControllerConfig.load(**self.overrides), geometry=self.inner.geometry,
                                         ir_spec=self.inner.ir_spec,
                                         calibration=self.inner.ir_sensors.calibration, capacity=w.scene.container_capacity)
        return self.ctl.predict(observation, state, None, deterministic)


def baseline_policy(env, controller_overrides: dict | None = None):
    """The paper's controller for ``env``, with its IR calibration; the Harvest controller
    (:class:`HarvestBaseline`) for an env with 7 actions (``Harvest-v0``)."""
    inner = env.unwrapped
    if env.action_space.shape == (7,):  # Harvest-v0
        return HarvestBaseline(inner, controller_overrides)
    from baselines import ControllerConfig, PaperController

    return PaperController(ControllerConfig.load(**(controller_overrides or {})), geometry=inner.geometry,
                           ir_spec=inner.ir_spec, calibration=inner.ir_sensors.calibration)


def camera_baseline_policy(env, controller_overrides: dict | None = None):
    """The paper's controller re-targeting its approach on the camera stream, for a Pick env with
    ``obs_mode="camera"``."""
    from baselines import ControllerConfig, PaperController

    inner = env.unwrapped
    require_obs_mode(env, "baseline-camera", "camera")
    return PaperController(ControllerConfig.load(**(controller_overrides or {})), geometry=inner.geometry,
                           ir_spec=inner.ir_spec, calibration=inner.ir_sensors.calibration, camera_stream=True)


camera_baseline_policy.env_kwargs = {"obs_mode": "camera"}


def cameras_baseline_policy(env, controller_overrides: dict | None = None):
    """The paper's controller on both cameras, for a Pick env with ``obs_mode="cameras"``: its
    approach re-targeted on the platform camera's stream, its search centred on the container
    camera's bottom view where it has a recent detection, its stem move on that camera's D_max,
    backing off while both streams are lost as its camera-aimed teacher twin does
    (``CAMERAS_BASELINE_OVERRIDES``, unless ``controller_overrides`` say otherwise)."""
    from baselines import ControllerConfig, PaperController

    inner = env.unwrapped
    require_obs_mode(env, "baseline-cameras", "cameras")
    config = ControllerConfig.load(**{**CAMERAS_BASELINE_OVERRIDES, **(controller_overrides or {})})
    return PaperController(config, geometry=inner.geometry, ir_spec=inner.ir_spec,
                           calibration=inner.ir_sensors.calibration, camera_stream=True, bottom_view=True)


cameras_baseline_policy.env_kwargs = {"obs_mode": "cameras"}


def oracle_policy(env, stem_length: float | None = None, margin: float | None = None,
                  hold_tolerance: float | None = None, cut_tolerance: float | None = None,
                  realign_before_cut: bool | None = None, approach_on_first_look: bool | None = None,
                  target_from: str | None = None, back_off_when_lost: float | None = None):
    """The privileged scripted reference, ``baselines.oracle.OraclePolicy``; options (SI units)
    given as None keep its defaults."""
    from baselines.oracle import OraclePolicy

    options = {k: v for k, v in (("stem_length", stem_length), ("margin", margin),
                                 ("hold_tolerance", hold_tolerance), ("cut_tolerance", cut_tolerance),
                                 ("realign_before_cut", realign_before_cut),
                                 ("approach_on_first_look", approach_on_first_look), ("target_from", target_from),
                                 ("back_off_when_lost", back_off_when_lost))
               if v is not None}
    return OraclePolicy(env, **options)


CAMERAS_ORACLE_OPTIONS = {"hold_tolerance": 0.010, "cut_tolerance": 0.004, "target_from": "cameras",
                          "back_off_when_lost": 0.5}
"""The options of ``oracle-cameras``: the camera student's teacher (``configs/distill/
dagger_realistic_recovery.yaml``'s ``teacher_options``), aimed where the two cameras put the target,
backing off while both streams have reported nothing for 0.5 s (five images at 10 Hz, past the
errors' 0.3 s correlation time and the 0.1 s latency; ``OraclePolicy``'s ``back_off_when_lost``)."""


CAMERAS_BASELINE_OVERRIDES = {"stem_d_max": "bottom_view",
                              "back_off_when_lost_s": CAMERAS_ORACLE_OPTIONS["back_off_when_lost"]}
"""The ``configs/baseline.yaml`` overrides of ``baseline-cameras``: the stem move's D_max from the
container camera (Fig. 11(b)'s bottom view), and the back-off of ``oracle-cameras`` (0.5 s) while
both streams are lost, so that the scripted row on the student's sensors recovers a knocked
target as the student's teacher does (``docs/experiments.md``, "The controller on both cameras
backs off too")."""


def cameras_oracle_policy(env):
    """The oracle aimed by the cameras (``CAMERAS_ORACLE_OPTIONS``), on ``obs_mode="cameras"``: the
    camera student's teacher, a privileged reference that knows the target's position only as the
    cameras report it."""
    require_obs_mode(env, "oracle-cameras", "cameras")
    return oracle_policy(env, **CAMERAS_ORACLE_OPTIONS)


cameras_oracle_policy.env_kwargs = {"obs_mode": "cameras"}


__all__ = ["CAMERAS_BASELINE_OVERRIDES", "CAMERAS_ORACLE_OPTIONS", "require_obs_mode", "HarvestBaseline",
           "RandomPolicy", "baseline_policy", "camera_baseline_policy", "cameras_baseline_policy",
           "cameras_oracle_policy", "oracle_policy"]
