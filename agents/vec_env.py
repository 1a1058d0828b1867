"""SB3's ``SubprocVecEnv`` with workers that poll their pipe before they sleep on it.

``PollingSubprocVecEnv`` is ``SubprocVecEnv`` with SB3's own worker function reading its
commands through ``berry_env.vector.PollingConnection`` (see ``berry_env/vector.py`` for
why a sleeping worker is slow on a virtual machine, and what polling costs).  Commands,
results and episodes are those of ``SubprocVecEnv``; only the start-up differs, and it
follows SB3's (forkserver where the platform has it, else spawn).
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable

import gymnasium as gym
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper
from stable_baselines3.common.vec_env.subproc_vec_env import _worker

from berry_env.vector import DEFAULT_POLL_S, PollingConnection, check_poll_s


def _polling_worker(remote, parent_remote, env_fn_wrapper, poll_s: float) -> None:
    """SB3's worker, reading its commands through a ``PollingConnection``."""
    _worker(PollingConnection(remote, poll_s), parent_remote, env_fn_wrapper)


class PollingSubprocVecEnv(SubprocVecEnv):
    """``SubprocVecEnv`` whose workers poll their pipe for up to ``poll_s`` [s] before blocking."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]], start_method: str | None = None,
                 poll_s: float = DEFAULT_POLL_S) -> None:
        self.poll_s = check_poll_s(poll_s)
        self.waiting = False
        self.closed = False
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes, self.work_remotes = zip(*[ctx.Pipe() for _ in env_fns], strict=True)
        self.processes = []
        for work_remote, remote, env_fn in zip(self.work_remotes, self.remotes, env_fns, strict=True):
            args = (work_remote, remote, CloudpickleWrapper(env_fn), self.poll_s)
            process = ctx.Process(target=_polling_worker, args=args, daemon=True)
            process.start()
            self.processes.append(process)
            work_remote.close()
        self.remotes[0].send(("get_spaces", None))
        observation_space, action_space = self.remotes[0].recv()
        VecEnv.__init__(self, len(env_fns), observation_space, action_space)
