"""The ``berry`` command: ``berry demo``, ``episodes``, ``record``, ``eval``, ``bench``,
``train`` and ``paper`` (``berry --help``; also ``python -m berry_cli``).

The top of the project's layers: it uses ``agents`` (evaluation, training, the benchmark),
``baselines`` (the paper's controller) and ``berry_env`` (the envs), and none of them uses it.
"""

from berry_cli.cli import build_parser, main

__all__ = ["build_parser", "main"]
