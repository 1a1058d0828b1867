"""Vector-env workers that poll their pipe before they sleep on it.

A worker process of Gymnasium's ``AsyncVectorEnv`` (or SB3's ``SubprocVecEnv``)
blocks on its pipe between two commands, and the operating system puts its core
to sleep.  On a virtual machine, and with a PickDense-sized working set, the
first step after such a sleep is slow: on the project's 2-core KVM guest a
PickDense step after 0.4 ms asleep takes 1.5-1.9 times as long as one run back
to back (``benchmarks/vec_scaling.py``).  A vector env waits for that in every
step.

``polling_worker`` is Gymnasium's own worker with one change: before each
receive it polls the pipe, yielding the core to any other runnable process
between polls (``os.sched_yield``), for at most ``poll_s`` seconds, and only then
blocks as before.  The commands, their order and every result are unchanged, so
episodes are the same as with the default worker; what it costs is up to
``poll_s`` of a core's time each time the main process pauses for longer (a PPO
update, say), and it is meant for at most one worker per core::

    import gymnasium as gym
    import berry_env
    from berry_env.vector import polling_worker

    envs = gym.make_vec("berry_env/PickDense-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"worker": polling_worker, "context": "forkserver"})

``polling_worker_with(0.005)`` gives one that polls for another time.
SB3's version is ``agents.vec_env.PollingSubprocVecEnv``.  This module needs only
the standard library and Gymnasium.
"""

from __future__ import annotations

import functools
import math
import os
import time
from numbers import Real

PIPE_ERRORS = (EOFError, BrokenPipeError, ConnectionResetError)
"""What a ``multiprocessing`` connection raises when the process at its other end has gone."""

DEFAULT_POLL_S = 0.002
"""[s] how long a worker polls its pipe before it blocks.  Our choice, because a vector env's
next command normally comes within about one env step (about 1 ms for PickDense-v0 on the
project's 2-core machine) of the worker's reply, and a longer pause (a policy update) then costs
the worker at most 2 ms of CPU."""


def check_poll_s(poll_s) -> float:
    """``poll_s`` [s] as a float, or ValueError naming it unless it is a finite number >= 0."""
    if isinstance(poll_s, bool) or not isinstance(poll_s, Real) or not math.isfinite(poll_s) or poll_s < 0:
        raise ValueError(f"poll_s must be a finite number of seconds >= 0, got {poll_s!r}")
    return float(poll_s)


class PollingConnection:
    """A ``multiprocessing`` connection whose ``recv`` first polls for up to ``poll_s`` [s],
    yielding the core between polls, and only then blocks; everything else is the wrapped
    connection's."""

    def __init__(self, connection, poll_s: float = DEFAULT_POLL_S) -> None:
        self._connection = connection
        self.poll_s = check_poll_s(poll_s)

    def recv(self):
        conn = self._connection
        if self.poll_s > 0.0 and not conn.poll():
            end = time.perf_counter() + self.poll_s
            while not conn.poll():
                if time.perf_counter() >= end:
                    break
                os.sched_yield()
        return conn.recv()

    def __getattr__(self, name):
        return getattr(self._connection, name)


def polling_worker(index, env_fn, pipe, parent_pipe, shared_memory, error_queue, *rest,
                   poll_s: float = DEFAULT_POLL_S) -> None:
    """Gymnasium's ``AsyncVectorEnv`` worker (its ``worker=`` argument, with the arguments of the
    installed Gymnasium's own worker: ``rest`` is its autoreset mode, and from Gymnasium 1.4 on its
    semaphore) reading its commands through a ``PollingConnection``; ``poll_s`` [s] as there."""
    from gymnasium.vector.async_vector_env import _async_worker

    _async_worker(index, env_fn, PollingConnection(pipe, poll_s), parent_pipe, shared_memory, error_queue, *rest)

def polling_worker_with(poll_s: float):
    """``polling_worker`` polling for ``poll_s`` [s], checked here (ValueError naming a bad value)
    rather than in the worker process."""
    return functools.partial(polling_worker, poll_s=check_poll_s(poll_s))
