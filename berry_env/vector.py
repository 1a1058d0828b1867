"""Vector-env workers that poll their pipe before they sleep on it.

A worker process of Gymnasium's ``AsyncVectorEnv`` (or SB3's ``SubprocVecEnv``)
blocks on its pipe between two commands, and the operating system puts its core
to sleep.  On a virtual machine, and with a PickDense-sized working set, the
first step after such a sleep is slow: on the project's 2-core KVM guest a
PickDense step after 0.4 ms asleep takes 1.5-1.9 times as long as one run back
to back (``benchmarks/vec_scaling.py``).  A vector env waits for that in every
step.

``polling_worker`` speaks the protocol of Gymnasium's own worker (the commands
``reset``, ``reset-noop``, ``step``, ``close``, ``_call``, ``_setattr`` and
``_check_spaces``, the autoreset modes and, from Gymnasium 1.4 on, the step
semaphore) with one change: before each receive it polls the pipe, yielding the core to any other runnable process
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
SB3's version is ``agents.training.vec_env.PollingSubprocVecEnv``.  This module needs only
the standard library and Gymnasium.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
import traceback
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
    """A worker for Gymnasium's ``AsyncVectorEnv`` (its ``worker=`` argument, called with the
    arguments Gymnasium gives its own worker: ``rest`` is the autoreset mode and, from Gymnasium 1.4
    on, the semaphore that limits how many workers step at once), reading its commands through a
    ``PollingConnection`` that polls for ``poll_s`` [s]."""
    from gymnasium.spaces.utils import is_space_dtype_shape_equiv
    from gymnasium.vector import AutoresetMode
    from gymnasium.vector.utils import write_to_shared_memory

    autoreset_mode = rest[0] if rest else AutoresetMode.NEXT_STEP
    semaphore = rest[1] if len(rest) > 1 else None
    pipe = PollingConnection(pipe, poll_s)
    env = env_fn()
    observation_space, action_space = env.observation_space, env.action_space
    autoreset, observation = False, None
    parent_pipe.close()
    try:
        while True:
            command, data = pipe.recv()
            permit_held = semaphore is not None and command in ("reset", "step")
            if permit_held:
                semaphore.acquire()
            try:
                if command == "reset":
                    observation, info = env.reset(**data)
                    if shared_memory:
                        write_to_shared_memory(observation_space, index, observation, shared_memory)
                        observation = None
                        autoreset = False
                    if permit_held:  # released before ``send``, which waits for the main process
                        permit_held = False
                        semaphore.release()
                    pipe.send(((observation, info), True))
                elif command == "reset-noop":
                    pipe.send(((observation, {}), True))
                elif command == "step":
                    if autoreset_mode == AutoresetMode.NEXT_STEP and autoreset:
                        observation, info = env.reset()
                        reward, terminated, truncated = 0, False, False
                    else:
                        observation, reward, terminated, truncated, info = env.step(data)
                    if autoreset_mode == AutoresetMode.NEXT_STEP:
                        autoreset = terminated or truncated
                    elif autoreset_mode == AutoresetMode.SAME_STEP and (terminated or truncated):
                        reset_observation, reset_info = env.reset()
                        info = {"final_info": info, "final_obs": observation, **reset_info}
                        observation = reset_observation
                    elif autoreset_mode not in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
                        raise ValueError(f"Unexpected autoreset_mode: {autoreset_mode}")
                    if shared_memory:
                        write_to_shared_memory(observation_space, index, observation, shared_memory)
                        observation = None
                    if permit_held:
                        permit_held = False
                        semaphore.release()
                    pipe.send(((observation, reward, terminated, truncated, info), True))
                elif command == "close":
                    pipe.send((None, True))
                    break
                elif command == "_call":
                    name, args, kwargs = data
                    if name in ("reset", "step", "close", "_setattr", "_check_spaces"):
                        raise ValueError(f"Trying to call function `{name}` with `call`, use `{name}` directly instead.")
                    attr = env.get_wrapper_attr(name)
                    pipe.send((attr(*args, **kwargs) if callable(attr) else attr, True))
                elif command == "_setattr":
                    name, value = data
                    env.set_wrapper_attr(name, value)
                    pipe.send((None, True))
                elif command == "_check_spaces":
                    obs_mode, single_obs_space, single_action_space = data
                    same_obs = (single_obs_space == observation_space if obs_mode == "same"
                                else is_space_dtype_shape_equiv(single_obs_space, observation_space))
                    pipe.send(((same_obs, single_action_space == action_space), True))
                else:
                    raise RuntimeError(f"Received unknown command `{command}`. Must be one of [`reset`, `step`, "
                                       "`close`, `_call`, `_setattr`, `_check_spaces`].")
            finally:
                if permit_held:
                    semaphore.release()
    except (KeyboardInterrupt, Exception):
        error_type, error_message, _ = sys.exc_info()
        error_queue.put((index, error_type, error_message, traceback.format_exc()))
        pipe.send((None, False))
    finally:
        env.close()


def polling_worker_with(poll_s: float):
    """``polling_worker`` polling for ``poll_s`` [s], checked here (ValueError naming a bad value)
    rather than in the worker process."""
    return functools.partial(polling_worker, poll_s=check_poll_s(poll_s))
