"""Policies by name: the one table behind ``berry eval``, ``berry bench``, ``berry episodes``,
``berry record``, ``berry demo`` and :func:`agents.evaluation.evaluate`.

A policy is any object with stable-baselines3's ``predict(observation, state=None,
episode_start=None, deterministic=True) -> (action, state)``; it may also have ``seed(seed)``
and ``reset(index)``, which the evaluator calls before each episode.  A name is read once, by
:func:`resolve_policy`, into a :class:`PolicySpec` (what to build: its kind, the algorithm, the
env kwargs it needs, a student's history and hand-over, a residual model's base), and
:func:`build_policy` builds it for an env; :func:`make_policy` does both.  The names:

* ``baseline``: the paper's controller (``baselines.PaperController``); on ``Harvest-v0``
  (7 actions) the Harvest controller, rebuilt each episode with that episode's container
  capacity.  Option ``controller_overrides``: settings of ``configs/baseline.yaml``, e.g.
  ``{"target_x_mm": 4.0}``.
* ``baseline-camera``: the paper's controller re-targeting its approach on the platform camera's
  detection stream (``PaperController(camera_stream=True)``), on the env's ``obs_mode="camera"``,
  which its spec's ``env_kwargs`` ask for.  Option ``controller_overrides``.
* ``baseline-cameras``: the same on both cameras (``obs_mode="cameras"``): its search centred on the
  container camera's bottom view where it has a recent detection, its stem move on that camera's
  D_max, backing off while both streams are lost (``agents.inference.scripted.CAMERAS_BASELINE_OVERRIDES``).
  Option ``controller_overrides``.
* ``random``: uniform random actions.
* ``oracle``: the privileged scripted reference (``baselines.oracle.OraclePolicy``), which reads
  the simulator's state.  Options (SI): ``stem_length``, ``margin``, ``hold_tolerance``,
  ``cut_tolerance``, ...  (``agents.inference.scripted``).
* ``oracle-cameras``: the oracle aimed where the two cameras put the target, with the camera
  student's teacher's settings (it backs off while both streams have lost the target), on
  ``obs_mode="cameras"``: a privileged reference.

Any other name that ends in ``.zip``, or names a file (``PATH`` or ``PATH.zip``), is a
stable-baselines3 model: loaded as the algorithm that trained it and run through
``agents.inference.portable.inference_policy`` (a residual model through
``agents.inference.residual.ResidualAgent``, a ``berry distill`` student through
``agents.inference.history.HistoryPolicy``).  Option ``backend``: ``portable`` (the same bits on
every CPU), ``torch`` (the model's own ``predict``) or None (``$BERRY_POLICY_BACKEND``, else
``portable``).  Option ``handover`` (a student only): ``"paper"`` (the paper's alignment and cut
once the berry is swallowed, ``agents.inference.handover``), ``"paper_bottom_view"`` (the same,
the stem move's D_max from the container camera) or ``"none"``; by default the student's saved
config says.

A folder holding an RLlib checkpoint (``berry train``'s ``OUT_DIR/checkpoint`` of a ``backend:
rllib`` config) is that PPO policy (``agents.inference.rllib_policy.RLlibPolicy``: the mean
action, through torch, so its last bits may differ between CPUs); it needs the ``ray`` extra.

A name of the form ``module:attribute`` (Gymnasium's entry-point convention) is the factory
``attribute`` of the importable ``module``, e.g. ``berry eval --policy mylab.policies:StayStill``.
More policies are added by name with :func:`register_policy`::

    import numpy as np

    from agents.inference.registry import register_policy

    class StayStill:
        def __init__(self, env):
            self.action = np.zeros(env.action_space.shape, dtype=np.float32)

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return self.action, state

    register_policy("still", StayStill)          # berry eval --policy still, evaluate("still", ...)

With ``workers > 1`` the evaluator sends the resolved spec, and with it the factory, to its worker
processes, which import the factory's module by name: a factory defined at the top level of an
importable module works; a lambda or a class defined inside a function does not.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.inference.scripted import (RandomPolicy, baseline_policy, camera_baseline_policy, cameras_baseline_policy,
                                       cameras_oracle_policy, oracle_policy)

PolicyFactory = Callable[..., object]
"""``factory(env, **options)`` -> an object with SB3's ``predict``."""

BUILTIN_POLICIES = ("baseline", "baseline-camera", "baseline-cameras", "random", "oracle", "oracle-cameras")
"""The names that are always there, in the order :func:`policy_names` lists them first."""

MODEL_SUFFIX = ".zip"

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
"""The shipped models (``agents/policies/*.zip``, each with its training config beside it)."""

POLICY_KINDS = ("factory", "model", "student", "residual", "rllib")
"""What a :class:`PolicySpec` builds: a registered or ``module:attribute`` factory, a plain SB3
model, a ``berry distill`` student (its config has ``history``), a residual SB3 model (its config
says ``residual: true``), an RLlib checkpoint."""

MODEL_OPTIONS = ("backend", "handover")
"""The options of an SB3 model: ``backend`` for any, ``handover`` for a student only."""
RLLIB_OPTIONS = ("sample",)
"""The options of an RLlib checkpoint (``RLlibPolicy``)."""


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """What a policy name stands for, read once by :func:`resolve_policy`; :func:`build_policy`
    builds it for an env.  ``name``: as given; ``kind``: one of :data:`POLICY_KINDS`;
    ``factory``: the callable of a ``factory`` kind; ``path``: the model zip or checkpoint
    folder; ``algorithm``: the SB3 algorithm that trained a model (lower case; None: unknown,
    tried in the table's order); ``env_kwargs``: what the policy needs of its env (``obs_mode``);
    ``history``: a student's number of stacked observations; ``handover``: a student's hand-over
    (``"none"`` or ``"paper"``); ``closing_head``: the path of a student's closing head, if any;
    ``residual``: a residual model's ``scale``, ``base``, ``gate`` and ``opening``; ``options``: the
    remaining options, passed to the factory or the model's inference (``backend``)."""

    name: str
    kind: str
    factory: PolicyFactory | None = None
    path: str | None = None
    algorithm: str | None = None
    env_kwargs: dict = dataclasses.field(default_factory=dict)
    history: int | None = None
    handover: str | None = None
    closing_head: str | None = None
    residual: dict | None = None
    options: dict = dataclasses.field(default_factory=dict)


_FACTORIES: dict[str, PolicyFactory] = {
    "baseline": baseline_policy,
    "baseline-camera": camera_baseline_policy,
    "baseline-cameras": cameras_baseline_policy,
    "random": RandomPolicy,
    "oracle": oracle_policy,
    "oracle-cameras": cameras_oracle_policy,
}


def register_policy(name: str, factory: PolicyFactory, replace: bool = False) -> None:
    """Make ``name`` a policy: ``make_policy(name, env, **options)`` returns ``factory(env,
    **options)``, an object with SB3's ``predict(observation, state=None, episode_start=None,
    deterministic=True)``.  A factory's ``env_kwargs`` attribute (a dict), if it has one, is what
    the policy needs of its env (``baseline-camera``'s ``obs_mode``).  ValueError for a name
    already taken (unless ``replace``), an empty one, or one ending in ``.zip`` (those are model
    paths); TypeError if ``factory`` is not callable."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a policy name must be a non-empty string, got {name!r}")
    if name.endswith(MODEL_SUFFIX):
        raise ValueError(f"policy name {name!r} ends in {MODEL_SUFFIX!r}: such names are SB3 model paths")
    if not callable(factory):
        raise TypeError(f"the factory of policy {name!r} must be callable, got {type(factory).__name__}")
    if name in _FACTORIES and not replace:
        raise ValueError(f"policy {name!r} is already registered (pass replace=True to replace it)")
    _FACTORIES[name] = factory


def shipped_policies(policy_dir: Path = POLICY_DIR) -> list[Path]:
    """The SB3 zips shipped with the package (``agents/policies/*.zip``), sorted."""
    return sorted(policy_dir.glob("*.zip"))


def policy_names() -> tuple[str, ...]:
    """The registered policy names: the built-in ones, then the others in registration order.
    (SB3 model paths are policies too without being registered.)"""
    return tuple(_FACTORIES)


def _choices() -> str:
    return (f"choose one of {list(policy_names())}, a factory as 'module:attribute' or the path of an SB3 "
            "model zip (PATH.zip)")


def _accepted_options(factory, skip: int = 1) -> list[str] | None:
    """The keyword options ``factory`` takes after its first ``skip`` parameters (the env and, for
    a model, the path); None where it takes any (``**kwargs``) or has no signature to read."""
    try:
        params = list(inspect.signature(factory).parameters.values())[skip:]
    except (TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return [p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                 inspect.Parameter.KEYWORD_ONLY)]


def _check_options(name: str, accepted: list[str] | tuple[str, ...] | None, options: dict) -> None:
    """ValueError naming the options of ``options`` that are not ``accepted`` (None: any are)."""
    if accepted is None:
        return
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"policy {name!r} takes no option(s) {unknown}; its options: {list(accepted) or 'none'}")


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


def _model_spec(name: str, options: dict) -> PolicySpec:
    """The spec of the SB3 model zip ``name`` (``PATH.zip`` or ``PATH``), from its saved training
    config, read here once."""
    from agents.inference.algorithms import algorithm_of_zip, model_config
    from agents.inference.handover import check_handover
    from agents.inference.portable import check_backend

    path = name if os.path.exists(name) else name + MODEL_SUFFIX
    if not os.path.isfile(path):
        raise ValueError(f"unknown policy {name!r}: no such model file; {_choices()}")
    _check_options(name, MODEL_OPTIONS, options)
    if options.get("backend") is not None:
        check_backend(options["backend"])
    meta = model_config(path)
    saved = meta.get("env_kwargs") or {}
    common = {"name": name, "path": path, "algorithm": algorithm_of_zip(path, meta),
              "env_kwargs": {"obs_mode": saved["obs_mode"]} if "obs_mode" in saved else {},
              "options": {k: v for k, v in options.items() if k == "backend"}}
    if meta.get("history"):  # a student of berry distill: it acts on its last observations
        handover = options.get("handover")
        handover = (check_handover(meta.get("handover", "none"), f"the saved config of {name!r}") if handover is None
                    else check_handover(handover, "the policy option"))
        head = meta.get("closing_head_file")
        head_path = os.path.join(os.path.dirname(path), str(head)) if head else None
        if head_path is not None and not os.path.isfile(head_path):
            raise ValueError(f"the student's config names the closing head {head!r}, but {head_path!r} is not a file")
        return PolicySpec(kind="student", history=int(meta["history"]), handover=handover, closing_head=head_path,
                          **common)
    if "handover" in options:
        raise ValueError(f"handover is an option of a berry distill student; {name!r} is not one "
                         "(its saved config has no history)")
    if meta.get("residual"):
        residual = {"scale": float(meta.get("residual_scale", 0.5)), "base": meta.get("residual_base", "controller"),
                    "gate": meta.get("residual_gate", "always"), "opening": bool(meta.get("residual_opening", False))}
        return PolicySpec(kind="residual", residual=residual, **common)
    return PolicySpec(kind="model", **common)


def resolve_policy(name: str, options: dict | None = None) -> PolicySpec:
    """What policy ``name`` with ``options`` stands for, checked and read once: a registered name
    (:func:`policy_names`), a ``module:attribute`` factory, the path of an SB3 model zip, or an
    RLlib checkpoint folder.  Options given as None are left out, so the policy's defaults apply.
    TypeError if ``name`` is not a string; ValueError naming the value and the choices for an
    unknown name or a missing model file, and naming the option for one the policy does not
    take."""
    if not isinstance(name, str):
        raise TypeError(f"a policy is named by a string, got {name!r}; {_choices()}")
    options = {k: v for k, v in (options or {}).items() if v is not None}
    factory = _FACTORIES.get(name)
    if factory is None and is_entry_point(name):
        factory = load_entry_point(name)
    if factory is not None:
        _check_options(name, _accepted_options(factory), options)
        return PolicySpec(name=name, kind="factory", factory=factory,
                          env_kwargs=dict(getattr(factory, "env_kwargs", None) or {}), options=options)
    if is_rllib_checkpoint(name):
        _check_options(name, RLLIB_OPTIONS, options)
        return PolicySpec(name=name, kind="rllib", path=name, options=options)
    if name.endswith(MODEL_SUFFIX) or os.path.exists(name) or os.path.exists(name + MODEL_SUFFIX):
        return _model_spec(name, options)
    raise ValueError(f"unknown policy {name!r}: {_choices()}")


def build_policy(spec: PolicySpec, env: Any):
    """The policy ``spec`` describes, for ``env``."""
    if spec.kind == "factory":
        return spec.factory(env, **spec.options)
    if spec.kind == "rllib":
        from agents.inference.rllib_policy import RLlibPolicy

        return RLlibPolicy(env, spec.path, **spec.options)
    from agents.inference.algorithms import load_sb3_model
    from agents.inference.portable import inference_policy

    model = load_sb3_model(spec.path, spec.algorithm)
    backend = spec.options.get("backend")
    if spec.kind == "student":
        from agents.inference.closing_head import load_closing_head
        from agents.inference.handover import HANDOVER_CONTROLLER, PaperHandover
        from agents.inference.history import HistoryPolicy

        head = load_closing_head(spec.closing_head, backend) if spec.closing_head else None
        student = HistoryPolicy(inference_policy(model, backend), spec.history, head)
        if spec.handover == "none":
            return student
        if env.action_space.shape != (5,):
            raise ValueError(f"handover {spec.handover!r} needs a Pick env (5 actions), got action shape "
                             f"{env.action_space.shape}")
        if spec.handover == "paper_bottom_view" and getattr(env.unwrapped, "obs_mode", None) != "cameras":
            raise ValueError(f"handover 'paper_bottom_view' needs the container camera (obs_mode='cameras'), got "
                             f"obs_mode={getattr(env.unwrapped, 'obs_mode', None)!r}")
        return PaperHandover(student, baseline_policy(env, HANDOVER_CONTROLLER[spec.handover]))
    if spec.kind == "residual":
        from agents.inference.residual import ResidualAgent

        r = spec.residual
        return ResidualAgent(model, env, r["scale"], backend=backend, base=r["base"], gate=r["gate"],
                             opening=r["opening"])
    return inference_policy(model, backend)


def make_policy(name: str, env, **options):
    """The policy ``name`` for ``env``: ``build_policy(resolve_policy(name, options), env)``."""
    return build_policy(resolve_policy(name, options), env)


__all__ = ["BUILTIN_POLICIES", "POLICY_DIR", "POLICY_KINDS", "PolicyFactory", "PolicySpec", "build_policy", "is_entry_point",
           "is_rllib_checkpoint", "load_entry_point", "make_policy", "policy_names", "register_policy",
           "resolve_policy", "shipped_policies"]
