"""Groups of batched envs stepped in a background process, so that a learner can act meanwhile.

Training alternates two kinds of work on every step: the policy chooses actions (torch) and the
env computes what they lead to (numpy: acoustics, spectrograms). Done one after the other, each
waits for the other. :class:`EnvGroups` splits the envs into groups held by one worker process;
while the worker steps one group, the learner runs the policy on the group it has just received,
as Sample Factory's double-buffered sampling does. Every action still comes from the current
policy, so PPO stays exactly on-policy.

The worker is forked on Linux (what the learner has loaded is shared) and spawned elsewhere, where
``make_groups`` must be picklable (a module-level function or a ``functools.partial`` of one). It
ignores Ctrl-C, which the learner handles, and exits when the learner closes it or dies (its end
of the pipe is closed in the worker, so the pipe breaks); with steps still queued, closing
terminates it at once. An error in the worker is re-raised in the learner: a
:class:`SavibenchError` with its own one-line message, anything else with the worker's traceback.
"""

from __future__ import annotations

import multiprocessing
import signal
import sys
import time
import traceback
import weakref
from collections.abc import Callable, Sequence

import numpy as np

from savibench.errors import SavibenchError

GroupFactory = Callable[[], Sequence]  # builds the groups' vector envs, in the worker


def group_slices(num_envs: int, groups: int) -> list[slice]:
    """Contiguous, nearly equal slices of ``num_envs`` envs for ``groups`` groups (none empty)."""
    bounds = np.linspace(0, num_envs, min(groups, num_envs) + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _serve(connection, learner_end, make_groups: GroupFactory) -> None:
    """The worker's loop: run the learner's commands on the groups, in order, until told to close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if learner_end is not None:  # a forked copy of the learner's end would keep the pipe open after it dies
        learner_end.close()
    try:
        envs = list(make_groups())
    except BaseException as error:  # noqa: BLE001 - reported to the learner, which re-raises it
        _reply(connection, ("error", _describe(error)))
        return
    serving, busy = _reply(connection, ("ok", len(envs))), 0.0
    while serving:
        try:
            command, group, argument = connection.recv()
        except (EOFError, OSError):
            break
        if command == "close":
            break
        started = time.perf_counter()
        try:
            if command == "reset":
                result = envs[group].reset(seed=argument)
            elif command == "step":
                result = envs[group].step(argument)
            elif command == "busy":
                result, busy = busy, 0.0
            else:
                raise SavibenchError(f"unknown env worker command {command!r}.")
        except BaseException as error:  # noqa: BLE001
            reply = ("error", _describe(error))
        else:
            busy += time.perf_counter() - started
            reply = ("ok", result)
        serving = _reply(connection, reply)
    for env in envs:
        env.close()
    connection.close()


def _reply(connection, message) -> bool:
    """Send ``message`` to the learner; False if it is gone (killed), when nobody is left to tell."""
    try:
        connection.send(message)
    except OSError:
        return False
    return True


def _describe(error: BaseException) -> tuple[bool, str]:
    if isinstance(error, SavibenchError):
        return True, str(error)
    return False, "".join(traceback.format_exception(error))


class EnvGroups:
    """Vector envs, one per group, stepped by a worker process; ``step_async`` / ``step_wait`` per group.

    Commands run in the order they are sent, so the learner can queue a step of every group and
    collect them one by one, acting on each as it arrives.
    """

    def __init__(self, make_groups: GroupFactory):
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        context = multiprocessing.get_context(method)
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_serve, daemon=True, name="savibench-envs",
                                        args=(child, self._connection if method == "fork" else None, make_groups))
        self._process.start()
        child.close()
        self._waiting: list[int] = []
        self._finalizer = weakref.finalize(self, _shut_down, self._connection, self._process, self._waiting)
        self.num_groups = self._receive()

    def _send(self, command: str, group: int, argument) -> None:
        try:
            self._connection.send((command, group, argument))
        except OSError:
            raise _died() from None

    def _receive(self):
        try:
            status, value = self._connection.recv()
        except (EOFError, OSError):
            raise _died() from None
        if status == "error":
            known, message = value
            if known:
                raise SavibenchError(message)
            raise RuntimeError(f"the env worker failed:\n{message}")
        return value

    def reset(self, group: int, seed: int | None) -> tuple[dict, dict]:
        """Reset one group's episodes with ``seed``; its observations and infos."""
        self._send("reset", group, seed)
        return self._receive()

    def step_async(self, group: int, actions: np.ndarray) -> None:
        """Queue a step of ``group`` with ``actions``; :meth:`step_wait` returns it."""
        self._send("step", group, actions)
        self._waiting.append(group)

    def step_wait(self, group: int) -> tuple:
        """The (observations, rewards, terminated, truncated, infos) of the oldest queued step, of ``group``."""
        if not self._waiting or self._waiting[0] != group:
            raise SavibenchError(f"step_wait({group}) out of order: the queued steps are of groups {self._waiting}.")
        self._waiting.pop(0)
        return self._receive()

    def busy_seconds(self) -> float:
        """Seconds the worker spent on commands since the last call; no step may be queued."""
        if self._waiting:
            raise SavibenchError(f"busy_seconds() with steps of groups {self._waiting} still queued.")
        self._send("busy", 0, None)
        return self._receive()

    def close(self) -> None:
        """Stop the worker (idempotent; also done when the object is garbage-collected)."""
        self._finalizer()


def _died() -> SavibenchError:
    return SavibenchError("the env worker process died (out of memory or killed); "
                          "rerun, with fewer --envs if memory is short.")


def _shut_down(connection, process, waiting: list[int]) -> None:
    if process.is_alive() and waiting:  # interrupted mid-rollout: the worker may be blocked sending a step
        process.terminate()
    if process.is_alive():
        try:
            connection.send(("close", 0, None))
        except OSError:
            pass
        process.join(timeout=10)
        if process.is_alive():
            process.terminate()
            process.join()
    connection.close()
