"""rl-zoo3's ``train`` script with the hyperparameters of a ``berry train`` config and berry_env's
polling ``SubprocVecEnv`` workers.

``python -m agents.training.zoo ARGS`` takes ``python -m rl_zoo3.train``'s arguments and runs it, with
two more options:

* ``--train-config configs/train/<name>.yaml``: rl-zoo3 trains with that config's hyperparameters
  (the config ``berry train`` reads: one file holds them for both).  :func:`zoo_hyperparams` turns
  it into rl-zoo3's hyperparameters (``n_timesteps``, ``n_envs``, ``policy``, ``policy_kwargs`` as
  a string, the algorithm's own keyword arguments, ``env_kwargs``, the residual policy's
  ``agents.inference.residual.ResidualWrapper`` as ``env_wrapper``, ``monitor_kwargs`` that log
  ``is_success``), written to a temporary hyperparameters file that is passed to rl-zoo3 as
  ``-conf`` (rl-zoo3 saves them with the run, in ``<run>/<env>/config.yml``).  ``--algo`` and
  ``--env`` default to the config's ``algo`` (its rl-zoo3 name: ``ppo_lstm`` for ``recurrentppo``)
  and ``env_id``; an ``--algo`` other than the config's is an error, another ``--env`` trains the
  same hyperparameters on that env.  ``-params`` still overrides single values, ``-n`` the number
  of timesteps.  Not carried over (they are rl-zoo3's command-line options, with rl-zoo3's
  defaults): ``seed`` (``--seed``), ``device`` (``--device``), ``vec_env`` (``--vec-env``),
  ``eval_freq`` and ``eval_episodes`` (``--eval-freq``, ``--eval-episodes``; rl-zoo3 does not re-seed
  its evaluation env), ``checkpoint_freq`` (``--save-freq``), ``torch_threads``
  (``--num-threads``), ``out_dir`` (``--log-folder``).
* ``--write-conf FILE`` (with ``--train-config``): write that hyperparameters file to ``FILE``
  and stop, for ``python -m rl_zoo3.train -conf FILE`` or to read what rl-zoo3 would get.

With ``--vec-env subproc`` its training and evaluation envs (and, with ``--optimize``, every
Optuna trial's) run in ``agents.training.vec_env.PollingSubprocVecEnv`` instead of SB3's stock
``SubprocVecEnv``: the same episodes, a worker that cannot build its env (a misspelt
``--env-kwargs`` key, say) names its error instead of ending in SB3's bare
``ConnectionResetError``, and workers that poll their pipe for 2 ms before they sleep on it
(1.2-2.1 times the stock workers' PickDense steps/s in ``benchmarks/vec_scaling.py``).  It uses rl-zoo3's own hook for this, ``ExperimentManager.default_vec_env_cls``
(meant for special vector envs), set before rl-zoo3 parses the arguments.  Without
``--train-config`` and ``--vec-env subproc`` it is rl-zoo3's script unchanged.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import yaml

RESIDUAL_WRAPPER = "agents.inference.residual.ResidualWrapper"
BERRY_TRAIN_ONLY_KEYS = ("history", "init_from", "init_log_std", "value_warmup_steps")
"""The ``berry train`` config keys rl-zoo3 has no equivalent of (a distilled student's weights,
input history and initial noise; the policy held fixed while the value network warms up)."""
MONITOR_KWARGS = "dict(info_keywords=('is_success',))"
"""What ``berry train``'s Monitor logs besides the episode's reward and length: ``is_success``."""

_ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "policy_kwargs", "env_kwargs", "env_wrapper", "monitor_kwargs",
             "normalize", "frame_stack", "vec_env_wrapper", "callback"}
"""rl-zoo3 hyperparameters that are not the algorithm's keyword arguments (a train config's
``hyperparams`` cannot hold them: ``berry train`` passes those to the algorithm)."""


def _python_dict(kwargs: dict) -> str:
    """``kwargs`` as the ``dict(key=value, ...)`` string that rl-zoo3 evaluates for ``policy_kwargs``."""
    bad = [k for k in kwargs if not (isinstance(k, str) and k.isidentifier())]
    if bad:
        raise ValueError(f"policy_kwargs keys must be Python identifiers, got {bad}")
    return "dict(" + ", ".join(f"{k}={v!r}" for k, v in kwargs.items()) + ")"


def zoo_hyperparams(cfg: dict) -> dict:
    """rl-zoo3's hyperparameters for one env (an entry of its hyperparameters file) that train as the
    ``berry train`` config ``cfg`` (as :func:`agents.training.train.load_config` returns it) does."""
    berry_only = sorted(k for k in BERRY_TRAIN_ONLY_KEYS if cfg.get(k) is not None)
    if berry_only:
        raise ValueError(f"{berry_only}: rl-zoo3 has no equivalent of these berry train keys (a distilled "
                         "student's weights, input history and initial noise; the policy held fixed while the "
                         "value network warms up); train this config with berry train")
    clash = sorted(_ZOO_KEYS & set(cfg["hyperparams"]))
    if clash:
        raise ValueError(f"hyperparams {clash} are not keyword arguments of the algorithm "
                         "(policy_kwargs and n_envs have their own keys in a train config)")
    hp = {"n_envs": cfg["n_envs"], "n_timesteps": cfg["total_timesteps"], "policy": cfg["policy"]}
    hp.update(cfg["hyperparams"])
    if cfg["policy_kwargs"]:
        hp["policy_kwargs"] = _python_dict(cfg["policy_kwargs"])
    if cfg["env_kwargs"]:
        hp["env_kwargs"] = dict(cfg["env_kwargs"])
    if cfg["residual"]:
        wrapper = {"scale": cfg["residual_scale"], "base": cfg["residual_base"]}
        if cfg.get("residual_gate", "always") != "always":
            wrapper["gate"] = cfg["residual_gate"]
        if cfg.get("residual_opening"):
            wrapper["opening"] = True
        hp["env_wrapper"] = [{RESIDUAL_WRAPPER: wrapper}]
    hp["monitor_kwargs"] = MONITOR_KWARGS
    return hp


def write_zoo_conf(cfg: dict, path: str | Path, env_id: str | None = None, source: str | Path | None = None) -> Path:
    """Write rl-zoo3's hyperparameters file for the train config ``cfg`` (read from ``source``) to
    ``path``: its :func:`zoo_hyperparams` under ``env_id`` (default: the config's ``env_id``)."""
    path = Path(path)
    doc = {env_id or cfg["env_id"]: zoo_hyperparams(cfg)}
    header = f"# rl-zoo3 hyperparameters made by agents.training.zoo from {source or 'a berry train config'}\n"
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False))
    return path


def _option(argv: list[str], *names: str) -> str | None:
    """The value of the last of the options ``names`` in ``argv`` (``--name value`` or ``--name=value``)."""
    value = None
    for k, arg in enumerate(argv):
        for name in names:
            if arg == name and k + 1 < len(argv):
                value = argv[k + 1]
            elif arg.startswith(name + "="):
                value = arg.split("=", 1)[1]
    return value


def wants_subproc(argv: list[str]) -> bool:
    """Whether rl-zoo3's arguments ``argv`` ask for ``--vec-env subproc`` (also ``--vec-env=subproc``)."""
    for k, arg in enumerate(argv):
        if arg == "--vec-env" and k + 1 < len(argv):
            return argv[k + 1] == "subproc"
        if arg.startswith("--vec-env="):
            return arg.split("=", 1)[1] == "subproc"
    return False


def configure(argv: list[str]) -> type | None:
    """Point rl-zoo3's ``ExperimentManager`` at ``PollingSubprocVecEnv`` if ``argv`` asks for
    subprocess workers; returns the vector-env class it will use (None: rl-zoo3's choice)."""
    from rl_zoo3.exp_manager import ExperimentManager

    if not wants_subproc(argv):
        ExperimentManager.default_vec_env_cls = None
        return None
    from agents.training.vec_env import PollingSubprocVecEnv

    ExperimentManager.default_vec_env_cls = PollingSubprocVecEnv
    return PollingSubprocVecEnv


def zoo_argv(argv: list[str], train_config: str | Path, conf_path: str | Path) -> list[str]:
    """rl-zoo3's arguments for ``argv`` with the hyperparameters of ``train_config``: writes them to
    ``conf_path`` and returns ``argv`` with ``-conf conf_path``, and ``--algo`` and ``--env`` from
    the config where ``argv`` has none.  ValueError if ``argv`` has its own ``-conf`` or another
    algorithm."""
    from agents.inference.algorithms import algorithm_entry
    from agents.training.train import load_config

    cfg = load_config(train_config)
    if _option(argv, "-conf", "--conf-file") is not None:
        raise ValueError(f"--train-config {train_config} gives the hyperparameters: leave out -conf/--conf-file")
    zoo_algo = algorithm_entry(cfg["algo"]).zoo_name
    algo, env_id = _option(argv, "--algo"), _option(argv, "--env")
    if algo is not None and algo != zoo_algo:
        raise ValueError(f"--algo {algo}: {train_config} trains {cfg['algo']!r} (rl-zoo3's --algo {zoo_algo})")
    write_zoo_conf(cfg, conf_path, env_id, source=train_config)
    extra = [] if algo is not None else ["--algo", zoo_algo]
    extra += [] if env_id is not None else ["--env", cfg["env_id"]]
    return [*extra, *argv, "-conf", str(conf_path)]


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    ours = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    ours.add_argument("--train-config", default=None)
    ours.add_argument("--write-conf", default=None)
    args, argv = ours.parse_known_args(argv)
    if args.write_conf is not None and args.train_config is None:
        raise SystemExit("agents.training.zoo: --write-conf needs --train-config")
    with tempfile.TemporaryDirectory(prefix="berry-zoo-") as tmp:
        if args.train_config is not None:
            conf = args.write_conf or str(Path(tmp) / "hyperparams.yml")
            try:
                argv = zoo_argv(argv, args.train_config, conf)
            except ValueError as exc:
                raise SystemExit(f"agents.training.zoo: error: {exc}") from None
            if args.write_conf is not None:
                print(f"wrote rl-zoo3 hyperparameters of {args.train_config} to {conf}")
                return
        configure(argv)
        from rl_zoo3.train import train

        sys.argv = ["rl_zoo3.train", *argv]
        train()


if __name__ == "__main__":
    main()
