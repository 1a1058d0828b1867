"""The reinforcement-learning algorithms that ``berry train``, ``berry eval`` and rl-zoo3 runs use.

:data:`ALGORITHMS` is the one table of them: a training config's ``algo`` (lower case) names an
entry, which says where its class lives (``"stable_baselines3:PPO"``, ``"sb3_contrib:TQC"``), which
module its own policy classes live in (where it has its own: PPO, A2C and DDPG use policies of
other algorithms) and its name in rl-zoo3 (``--algo``).  The classes are imported only when asked
for, so that importing this module needs neither stable-baselines3 nor sb3-contrib.

* :func:`algorithm_class` gives the class of a name;
* :func:`algorithm_of_zip` tells which algorithm trained a model zip;
* :func:`load_sb3_model` loads a model zip as that algorithm;
* :func:`model_config` reads the training config saved beside a model zip.
"""

from __future__ import annotations

import importlib
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Algorithm:
    """One algorithm: ``target`` is ``"package:ClassName"``; ``policy_module`` the module prefix of the
    policy classes that are this algorithm's own (``None`` where it uses another's: PPO's and A2C's
    is SB3's common ``ActorCriticPolicy``, DDPG's is TD3's); ``zoo_name`` its ``--algo`` in rl-zoo3;
    ``extra`` the berry_env install extra that provides its package."""

    target: str
    policy_module: str | None
    zoo_name: str
    extra: str

    @property
    def package(self) -> str:
        return self.target.split(":", 1)[0]

    @property
    def class_name(self) -> str:
        return self.target.split(":", 1)[1]


ALGORITHMS: dict[str, Algorithm] = {
    "ppo": Algorithm("stable_baselines3:PPO", None, "ppo", "train"),
    "sac": Algorithm("stable_baselines3:SAC", "stable_baselines3.sac", "sac", "train"),
    "td3": Algorithm("stable_baselines3:TD3", "stable_baselines3.td3", "td3", "train"),
    "a2c": Algorithm("stable_baselines3:A2C", None, "a2c", "train"),
    "ddpg": Algorithm("stable_baselines3:DDPG", None, "ddpg", "train"),
    "tqc": Algorithm("sb3_contrib:TQC", "sb3_contrib.tqc", "tqc", "zoo"),
    # RecurrentPPO's policies (MlpLstmPolicy, ...) are defined in sb3_contrib.common.recurrent.policies
    "recurrentppo": Algorithm("sb3_contrib:RecurrentPPO", "sb3_contrib.common.recurrent", "ppo_lstm", "zoo"),
}
"""Algorithm name (a training config's ``algo``, lower case) -> :class:`Algorithm`.  The order is the
order in which :func:`load_sb3_model` tries them on a zip whose algorithm is not known."""


def algorithm_entry(name: str) -> Algorithm:
    """The :data:`ALGORITHMS` entry of ``name`` (any case); ValueError naming it and the known names."""
    try:
        return ALGORITHMS[str(name).lower()]
    except KeyError:
        raise ValueError(f"unknown algo {name!r}; available: {sorted(ALGORITHMS)}") from None


def algorithm_class(name: str) -> type:
    """The stable-baselines3 or sb3-contrib class of algorithm ``name`` (any case), e.g. ``TQC`` for
    ``"tqc"``.  ValueError for a name not in :data:`ALGORITHMS`; ImportError, saying which install
    extra provides it, if its package is not installed (``zoo`` for sb3-contrib's)."""
    entry = algorithm_entry(name)
    try:
        module = importlib.import_module(entry.package)
    except ImportError as exc:
        dist = entry.package.replace("_", "-")
        raise ImportError(f"algo {name!r} is {dist}'s {entry.class_name}, and {dist} is not installed: install "
                          f"the {entry.extra} extra (pip install -e '.[{entry.extra}]')") from exc
    return getattr(module, entry.class_name)


def model_config(path: str) -> dict:
    """The training config saved beside a model: ``<name>.yaml`` next to ``<name>.zip``, or the
    run folder's ``config.yaml`` (for ``best/best_model.zip`` and checkpoints); {} if none."""
    import yaml

    p = Path(path if path.endswith(".zip") else path + ".zip")
    for candidate in (p.with_suffix(".yaml"), p.parent / "config.yaml", p.parent.parent / "config.yaml"):
        if candidate.is_file():
            return yaml.safe_load(candidate.read_text()) or {}
    return {}


def algorithm_of_zip(path: str, config: dict | None = None) -> str | None:
    """The algorithm a model zip was trained with, lower case: the ``algo`` of its training config
    (``config``, else the one saved beside it, :func:`model_config`), else the algorithm whose own
    policy class the zip records (its ``policy_module``), else None."""
    algo = (model_config(path) if config is None else config).get("algo")
    if algo:
        return str(algo).lower()
    try:
        with zipfile.ZipFile(path if path.endswith(".zip") else path + ".zip") as z:
            module = json.loads(z.read("data"))["policy_class"].get("__module__", "")
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    return next((name for name, entry in ALGORITHMS.items()
                 if entry.policy_module and module.startswith(entry.policy_module)), None)


def load_sb3_model(path: str, algorithm: str | None = None):
    """Load an SB3 (or sb3-contrib) model zip, on the CPU, as the algorithm it was trained with
    (``algorithm``, else :func:`algorithm_of_zip`), or, where that is not known (or its package is not installed), as the
    first algorithm of :data:`ALGORITHMS` that loads it; sb3-contrib's are skipped where it is not
    installed.  (SB3's ``load`` builds the model with the policy class the zip records, so
    ``SAC.load`` of a TQC zip succeeds and gives a SAC holding a TQC policy: the algorithm has to be
    known, not guessed by trying.)  ValueError, naming what each algorithm raised, if none loads it."""
    known = algorithm if algorithm is not None else algorithm_of_zip(path)
    missing = None
    if known is not None:
        try:
            cls = algorithm_class(known)
        except ValueError:  # a name not in the table: try them all below
            cls = None
        except ImportError as exc:  # its package is not installed: try the others below
            cls, missing = None, str(exc)
        if cls is not None:
            return cls.load(path, device="cpu")
    errors = []
    for name, entry in ALGORITHMS.items():
        try:
            cls = algorithm_class(name)
        except ImportError:
            if entry.extra == "train":  # stable-baselines3 itself: nothing can load the zip
                raise
            continue
        try:
            return cls.load(path, device="cpu")
        except Exception as exc:  # each wrong algorithm raises something different
            errors.append(f"{cls.__name__}: {type(exc).__name__}")
    hint = f"; {missing}" if missing else ""
    raise ValueError(f"{path!r} is not a stable-baselines3 model zip this evaluator can load "
                     f"({'; '.join(errors)}){hint}")
