"""rl-zoo3's ``train`` script with berry_env's polling ``SubprocVecEnv`` workers.

``python -m agents.zoo_train ARGS`` takes exactly ``python -m rl_zoo3.train``'s arguments and
runs it.  With ``--vec-env subproc`` its training and evaluation envs (and, with ``--optimize``,
every Optuna trial's) run in ``agents.vec_env.PollingSubprocVecEnv`` instead of SB3's stock
``SubprocVecEnv``: the same episodes, a worker that cannot build its env (a misspelt
``--env-kwargs`` key, say) names its error instead of ending in SB3's bare
``ConnectionResetError``, and workers that poll their pipe for 2 ms before they sleep on it
(1.2-2.1 times the stock workers' PickDense steps/s in ``benchmarks/vec_scaling.py``; in short
PPO runs, where the update takes much of the time, the difference was within the noise:
``README.md``).  Without ``--vec-env subproc`` it is rl-zoo3's script unchanged.

It uses rl-zoo3's own hook for this, ``ExperimentManager.default_vec_env_cls`` (meant for
special vector envs), set before rl-zoo3 parses the arguments.
"""

from __future__ import annotations

import sys

from rl_zoo3.exp_manager import ExperimentManager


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
    if not wants_subproc(argv):
        ExperimentManager.default_vec_env_cls = None
        return None
    from agents.vec_env import PollingSubprocVecEnv

    ExperimentManager.default_vec_env_cls = PollingSubprocVecEnv
    return PollingSubprocVecEnv


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    configure(argv)
    from rl_zoo3.train import train

    sys.argv = ["rl_zoo3.train", *argv]
    train()


if __name__ == "__main__":
    main()
