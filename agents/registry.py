"""Policies by name: the one table behind ``berry eval``, ``berry bench``, ``berry episodes``,
``berry record``, ``berry demo`` and :func:`agents.evaluation.evaluate`.

A policy is any object with stable-baselines3's ``predict(observation, state=None,
episode_start=None, deterministic=True) -> (action, state)``; it may also have ``seed(seed)``
and ``reset(index)``, which the evaluator calls before each episode.  The built-in names:

* ``baseline``: the paper's controller (``baselines.PaperController``); on ``Harvest-v0``
  (7 actions) the Harvest controller, rebuilt each episode with that episode's container
  capacity (:class:`HarvestBaseline`).  Option ``controller_overrides``: settings of
  ``configs/baseline.yaml``, e.g. ``{"target_x_mm": 4.0}``.
* ``baseline-camera``: the paper's controller re-targeting its approach on the platform camera's
  detection stream (``PaperController(camera_stream=True)``), on the env's ``obs_mode="camera"``,
  which the evaluator sets for it (:func:`policy_env_kwargs`).  Option ``controller_overrides``.
* ``random``: uniform random actions (:class:`RandomPolicy`).
* ``oracle``: the privileged scripted reference (``baselines.oracle.OraclePolicy``), which reads
  the simulator's state.  Options (SI): ``stem_length``, ``margin``, ``hold_tolerance``,
  ``cut_tolerance``.

Any other name that ends in ``.zip``, or names a file (``PATH`` or ``PATH.zip``), is a
stable-baselines3 model: loaded as the algorithm that trained it and run through
``agents.portable_policy.inference_policy`` (a residual model through
``agents.residual.ResidualAgent``).  Option ``backend``: ``portable`` (the same bits on every
CPU), ``torch`` (the model's own ``predict``) or None (``$BERRY_POLICY_BACKEND``, else
``portable``).  Option ``handover`` (a ``berry distill`` student only): ``"paper"`` (the paper's
alignment and cut once the berry is swallowed, ``agents.handover``) or ``"none"``; by default the
student's saved config says.

A folder holding an RLlib checkpoint (``berry train``'s ``OUT_DIR/checkpoint`` of a ``backend:
rllib`` config) is that PPO policy (``agents.rllib_train.RLlibPolicy``: the mean action, through
torch, so its last bits may differ between CPUs); it needs the ``ray`` extra.

A name of the form ``module:attribute`` (Gymnasium's entry-point convention) is the factory
``attribute`` of the importable ``module``, e.g. ``berry eval --policy mylab.policies:StayStill``;
worker processes import it themselves.  More policies are added by name with
:func:`register_policy`::

    import numpy as np

    from agents.registry import register_policy

    class StayStill:
        def __init__(self, env):
            self.action = np.zeros(env.action_space.shape, dtype=np.float32)

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return self.action, state

    register_policy("still", StayStill)          # berry eval --policy still, evaluate("still", ...)

With ``workers > 1`` the evaluator builds its policies in worker processes, which find a
registered name only if importing the module that registers it is part of starting them (a
module the env or the policy's package imports); register in such a module, or evaluate with
one worker.
"""

from __future__ import annotations

import importlib
import inspect
import os
from collections.abc import Callable

PolicyFactory = Callable[..., object]
"""``factory(env, **options)`` -> an object with SB3's ``predict``."""

BUILTIN_POLICIES = ("baseline", "baseline-camera", "random", "oracle")
"""The names that are always there, in the order :func:`policy_names` lists them first."""

MODEL_SUFFIX = ".zip"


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
    if getattr(inner, "obs_mode", None) != "camera":
        raise ValueError(f"policy 'baseline-camera' needs a Pick env with obs_mode='camera', got "
                         f"obs_mode={getattr(inner, 'obs_mode', None)!r}")
    return PaperController(ControllerConfig.load(**(controller_overrides or {})), geometry=inner.geometry,
                           ir_spec=inner.ir_spec, calibration=inner.ir_sensors.calibration, camera_stream=True)


camera_baseline_policy.env_kwargs = {"obs_mode": "camera"}


def oracle_policy(env, stem_length: float | None = None, margin: float | None = None,
                  hold_tolerance: float | None = None, cut_tolerance: float | None = None,
                  realign_before_cut: bool | None = None, approach_on_first_look: bool | None = None,
                  target_from: str | None = None):
    """The privileged scripted reference, ``baselines.oracle.OraclePolicy``; options (SI units)
    given as None keep its defaults."""
    from baselines.oracle import OraclePolicy

    options = {k: v for k, v in (("stem_length", stem_length), ("margin", margin),
                                 ("hold_tolerance", hold_tolerance), ("cut_tolerance", cut_tolerance),
                                 ("realign_before_cut", realign_before_cut),
                                 ("approach_on_first_look", approach_on_first_look), ("target_from", target_from))
               if v is not None}
    return OraclePolicy(env, **options)


def sb3_policy(env, path: str, backend: str | None = None, handover: str | None = None):
    """The stable-baselines3 model at ``path`` (``PATH.zip`` or ``PATH``) as a policy for ``env``:
    a residual model (its training config says ``residual: true``) as a ``ResidualAgent`` on its
    ``residual_base`` (the paper's controller unless it says ``oracle``), with its ``residual_gate``
    and ``residual_opening``; a student of ``berry distill`` (its config has ``history``) as a
    ``HistoryPolicy``, handed over to the paper's alignment and cut once the berry is swallowed
    (``agents.handover.PaperHandover``) where ``handover`` (None: the saved config's, else
    ``"none"``) is ``"paper"``; any other through ``inference_policy`` with ``backend``."""
    from agents.algorithms import load_sb3_model, model_config
    from agents.portable_policy import inference_policy

    model = load_sb3_model(path)
    meta = model_config(path)
    if meta.get("history"):  # a student of berry distill: it acts on its last observations
        from agents.closing_head import load_closing_head
        from agents.distill import HistoryPolicy
        from agents.handover import PaperHandover, check_handover

        chosen = (check_handover(meta.get("handover", "none"), f"the saved config of {path!r}") if handover is None
                  else check_handover(handover, "the policy option"))
        student = HistoryPolicy(inference_policy(model, backend), int(meta["history"]),
                                load_closing_head(path, meta, backend))
        if chosen == "none":
            return student
        if env.action_space.shape != (5,):
            raise ValueError(f"handover 'paper' needs a Pick env (5 actions), got action shape {env.action_space.shape}")
        return PaperHandover(student, baseline_policy(env))
    if handover is not None:
        raise ValueError(f"handover is an option of a berry distill student; {path!r} is not one "
                         "(its saved config has no history)")
    if meta.get("residual"):
        from agents.residual import ResidualAgent

        return ResidualAgent(model, env, float(meta.get("residual_scale", 0.5)), backend=backend,
                             base=meta.get("residual_base", "controller"),
                             gate=meta.get("residual_gate", "always"), opening=bool(meta.get("residual_opening", False)))
    return inference_policy(model, backend)


_FACTORIES: dict[str, PolicyFactory] = {
    "baseline": baseline_policy,
    "baseline-camera": camera_baseline_policy,
    "random": RandomPolicy,
    "oracle": oracle_policy,
}


def register_policy(name: str, factory: PolicyFactory, replace: bool = False) -> None:
    """Make ``name`` a policy: ``make_policy(name, env, **options)`` returns ``factory(env,
    **options)``, an object with SB3's ``predict(observation, state=None, episode_start=None,
    deterministic=True)``.  ValueError for a name already taken (unless ``replace``), an empty
    one, or one ending in ``.zip`` (those are model paths); TypeError if ``factory`` is not
    callable."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a policy name must be a non-empty string, got {name!r}")
    if name.endswith(MODEL_SUFFIX):
        raise ValueError(f"policy name {name!r} ends in {MODEL_SUFFIX!r}: such names are SB3 model paths")
    if not callable(factory):
        raise TypeError(f"the factory of policy {name!r} must be callable, got {type(factory).__name__}")
    if name in _FACTORIES and not replace:
        raise ValueError(f"policy {name!r} is already registered (pass replace=True to replace it)")
    _FACTORIES[name] = factory


def policy_names() -> tuple[str, ...]:
    """The registered policy names: the built-in ones, then the others in registration order.
    (SB3 model paths are policies too without being registered.)"""
    return tuple(_FACTORIES)


def is_model_path(name: str) -> bool:
    """Whether ``name``, not being a registered policy, stands for an SB3 model: it ends in
    ``.zip`` or names a file (``PATH`` or ``PATH.zip``)."""
    return name.endswith(MODEL_SUFFIX) or os.path.exists(name) or os.path.exists(name + MODEL_SUFFIX)


def _choices() -> str:
    return (f"choose one of {list(policy_names())}, a factory as 'module:attribute' or the path of an SB3 "
            "model zip (PATH.zip)")


def _check_options(name: str, factory: PolicyFactory, options: dict, skip: int = 1) -> None:
    """ValueError naming the options ``factory`` does not take (its first ``skip`` parameters are
    the env and, for a model, the path)."""
    try:
        params = list(inspect.signature(factory).parameters.values())[skip:]
    except (TypeError, ValueError):  # no signature to read: let the call say
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return
    accepted = [p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                     inspect.Parameter.KEYWORD_ONLY)]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"policy {name!r} takes no option(s) {unknown}; its options: {accepted or 'none'}")


def is_rllib_checkpoint(name: str) -> bool:
    """Whether ``name`` is a folder holding an RLlib checkpoint (its ``learner_group``)."""
    return os.path.isdir(os.path.join(name, "learner_group"))


def is_entry_point(name: str) -> bool:
    """Whether ``name``, not being a registered policy or a model file, has the form
    ``module:attribute``."""
    module, sep, attribute = name.partition(":")
    return bool(sep and module and attribute and not os.path.exists(name))


def load_entry_point(name: str) -> PolicyFactory:
    """The factory that ``module:attribute`` names; ValueError naming it if the module does not
    import or has no such callable."""
    module_name, _, attribute = name.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"policy {name!r}: module {module_name!r} does not import ({exc})") from exc
    factory = module
    for part in attribute.split("."):
        factory = getattr(factory, part, None)
        if factory is None:
            raise ValueError(f"policy {name!r}: module {module_name!r} has no attribute {attribute!r}")
    if not callable(factory):
        raise ValueError(f"policy {name!r}: {attribute!r} is not callable")
    return factory


def check_policy_name(name: str) -> None:
    """ValueError, as :func:`make_policy` raises it, if ``name`` is neither a registered policy, a
    ``module:attribute`` factory that imports, nor the path of an existing SB3 model file
    (TypeError if it is not a string); builds nothing."""
    if not isinstance(name, str):
        raise TypeError(f"a policy is named by a string, got {name!r}; {_choices()}")
    if name in _FACTORIES or is_rllib_checkpoint(name):
        return
    if is_entry_point(name):
        load_entry_point(name)
        return
    if not is_model_path(name):
        raise ValueError(f"unknown policy {name!r}: {_choices()}")
    if not (os.path.exists(name) or os.path.exists(name + MODEL_SUFFIX)):
        raise ValueError(f"unknown policy {name!r}: no such model file; {_choices()}")


def _factory(name: str) -> PolicyFactory | None:
    """The factory of a registered name or a ``module:attribute``; None for a model or checkpoint."""
    factory = _FACTORIES.get(name)
    if factory is None and is_entry_point(name):
        factory = load_entry_point(name)
    return factory


def policy_env_kwargs(name: str) -> dict:
    """The env kwargs policy ``name`` needs (the evaluator builds its envs with them, under any
    the caller gives): a factory's ``env_kwargs`` attribute (``baseline-camera``: ``obs_mode``
    ``"camera"``), an SB3 model's saved ``obs_mode`` (its ``config.yaml``'s ``env_kwargs``), else none."""
    check_policy_name(name)
    factory = _factory(name)
    if factory is not None:
        return dict(getattr(factory, "env_kwargs", None) or {})
    if is_rllib_checkpoint(name):
        return {}
    from agents.algorithms import model_config

    saved = (model_config(name).get("env_kwargs") or {})
    return {"obs_mode": saved["obs_mode"]} if "obs_mode" in saved else {}


def make_policy(name: str, env, **options):
    """The policy ``name`` for ``env``: a registered name (:func:`policy_names`), a
    ``module:attribute`` factory, or the path of an SB3 model zip.  ``options`` go to its factory (``controller_overrides`` for ``baseline``,
    ``backend`` for a model); options given as None are left out, so the factory's defaults apply.
    ValueError naming the value and the choices for an unknown name or a missing model file, and
    naming the option for one the policy does not take."""
    check_policy_name(name)
    options = {k: v for k, v in options.items() if v is not None}
    factory = _factory(name)
    if factory is not None:
        _check_options(name, factory, options)
        return factory(env, **options)
    if is_rllib_checkpoint(name):
        from agents.rllib_train import RLlibPolicy

        _check_options(name, RLlibPolicy, options, skip=2)
        return RLlibPolicy(env, name, **options)
    _check_options(name, sb3_policy, options, skip=2)
    return sb3_policy(env, name, **options)
