"""SB3's ``SubprocVecEnv`` with workers that poll their pipe before they sleep on it, and that
say when they could not build their env.

``PollingSubprocVecEnv`` is ``SubprocVecEnv`` with a worker function (:func:`subproc_worker`,
the same commands and replies as SB3's own) reading its commands through
``berry_env.vector.PollingConnection`` (see ``berry_env/vector.py`` for why a sleeping worker
is slow on a virtual machine, and what polling costs).  Commands, results and episodes are
those of ``SubprocVecEnv``; the start-up follows SB3's (forkserver where the platform has it,
else spawn).

One more difference: each worker reports whether it built its env.  Where SB3's
``SubprocVecEnv`` only sees a broken pipe when a worker's env constructor raises (a
misspelt env kwarg, say), this one raises :class:`WorkerEnvBuildError` naming the worker and
the worker's own exception, after stopping the other workers.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Callable

import gymnasium as gym
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

from berry_env.vector import DEFAULT_POLL_S, PIPE_ERRORS, PollingConnection, check_poll_s

_BUILT, _FAILED = "env built", "env build failed"


class WorkerEnvBuildError(RuntimeError):
    """A worker of a ``PollingSubprocVecEnv`` could not build its env.  ``worker`` is its index,
    ``pid`` its process id, ``remote_type`` and ``remote_message`` the exception it raised (``None``
    if it died without one, ``exitcode`` then says how), ``remote_traceback`` its traceback."""

    def __init__(self, message: str, worker: int, pid: int | None, remote_type: str | None = None,
                 remote_message: str | None = None, remote_traceback: str | None = None,
                 exitcode: int | None = None) -> None:
        super().__init__(message)
        self.worker, self.pid, self.exitcode = worker, pid, exitcode
        self.remote_type, self.remote_message, self.remote_traceback = remote_type, remote_message, remote_traceback


def _build_and_report(env_fn: Callable[[], gym.Env], remote) -> gym.Env:
    """Build the worker's env and tell the main process how that went (before the worker loop).
    An env that is not a ``gymnasium.Env`` is a failure to build it (a TypeError naming its type)."""
    try:
        env = env_fn()
        if not isinstance(env, gym.Env):
            raise TypeError(f"the env function returned a {type(env).__module__}.{type(env).__qualname__}, "
                            "not a gymnasium.Env")
    except BaseException as exc:
        with contextlib.suppress(Exception):
            remote.send((_FAILED, type(exc).__name__, str(exc), traceback.format_exc()))
        raise
    remote.send((_BUILT,))
    return env


def subproc_worker(remote, parent_remote, env_fn: Callable[[], gym.Env]) -> None:
    """The loop of a ``SubprocVecEnv`` worker process: build the env with ``env_fn``, then answer
    the main process's commands on ``remote`` until ``close`` or the pipe closes, as SB3's own
    worker does (``step`` resets a finished episode and returns its last observation as
    ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` says whether it was cut
    short; ``reset``, ``render``, ``close``, ``get_spaces``, ``env_method``, ``get_attr``,
    ``has_attr``, ``set_attr``, ``is_wrapped``).  ``parent_remote`` is the main process's end of
    the pipe, closed here first."""
    parent_remote.close()
    env = env_fn()
    reset_info: dict | None = {}
    while True:
        try:
            cmd, data = remote.recv()
            if cmd == "step":
                observation, reward, terminated, truncated, info = env.step(data)
                done = terminated or truncated
                info["TimeLimit.truncated"] = truncated and not terminated
                if done:  # keep the last observation for the caller, then start the next episode
                    info["terminal_observation"] = observation
                    observation, reset_info = env.reset()
                remote.send((observation, reward, done, info, reset_info))
            elif cmd == "reset":
                maybe_options = {"options": data[1]} if data[1] else {}
                observation, reset_info = env.reset(seed=data[0], **maybe_options)
                remote.send((observation, reset_info))
            elif cmd == "render":
                remote.send(env.render())
            elif cmd == "close":
                env.close()
                remote.close()
                break
            elif cmd == "get_spaces":
                remote.send((env.observation_space, env.action_space))
            elif cmd == "env_method":
                method = env.get_wrapper_attr(data[0])
                remote.send(method(*data[1], **data[2]))
            elif cmd == "get_attr":
                remote.send(env.get_wrapper_attr(data))
            elif cmd == "has_attr":
                try:
                    env.get_wrapper_attr(data)
                    remote.send(True)
                except AttributeError:
                    remote.send(False)
            elif cmd == "set_attr":
                remote.send(setattr(env, data[0], data[1]))
            elif cmd == "is_wrapped":
                remote.send(is_wrapped(env, data))
            else:
                raise NotImplementedError(f"`{cmd}` is not implemented in the worker")
        except EOFError:
            break
        except KeyboardInterrupt:
            break


def _polling_worker(remote, parent_remote, env_fn_wrapper, poll_s: float) -> None:
    """:func:`subproc_worker`, reading its commands through a ``PollingConnection``, building its
    env through ``_build_and_report``."""
    subproc_worker(PollingConnection(remote, poll_s), parent_remote,
                   lambda: _build_and_report(env_fn_wrapper.var, remote))


class PollingSubprocVecEnv(SubprocVecEnv):
    """``SubprocVecEnv`` whose workers poll their pipe for up to ``poll_s`` [s] before blocking
    (0: they block at once, as SB3's do), and report a failure to build their env as a
    :class:`WorkerEnvBuildError`."""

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
        for i, remote in enumerate(self.remotes):
            try:
                report = remote.recv()
            except PIPE_ERRORS:
                report = None
            if report is None or report[0] != _BUILT:
                raise self._build_failed(i, report)
        self.remotes[0].send(("get_spaces", None))
        observation_space, action_space = self.remotes[0].recv()
        VecEnv.__init__(self, len(env_fns), observation_space, action_space)

    def _build_failed(self, i: int, report) -> WorkerEnvBuildError:
        """Stop every worker and say why worker ``i`` has no env (``report``: what it sent, or None)."""
        process = self.processes[i]
        for remote in self.remotes:
            with contextlib.suppress(Exception):
                remote.close()
        for p in self.processes:
            p.join(timeout=5.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5.0)
        self.closed = True
        where = f"worker {i} of {len(self.processes)} (pid {process.pid})"
        if report is not None and report[0] == _FAILED:
            _, kind, message, tb = report
            return WorkerEnvBuildError(f"{where} could not build its env: {kind}: {message}", i, process.pid,
                                       kind, message, tb, process.exitcode)
        code = process.exitcode
        how = "still running" if code is None else (f"killed by signal {-code}" if code < 0 else f"exit code {code}")
        return WorkerEnvBuildError(f"{where} died while building its env ({how}), without an exception to report",
                                   i, process.pid, exitcode=code)
