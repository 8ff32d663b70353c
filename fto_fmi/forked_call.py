"""One function call in a forked child process, beside the caller's own work (e.g. ``reproduce``'s figures
drawn while the seeds simulate: matplotlib holds the GIL, so a thread would slow the simulation down).

:func:`start` forks a child that runs ``fn()``, hands its result (or its exception, pickled) back through a
pipe and leaves with ``os._exit``; :meth:`ForkedCall.result` waits for it and returns the result or raises
the exception. Where forking is unsafe or missing (:func:`can_fork` false: no ``os.fork``, or more than one
Python thread) the call runs in this process when its result is asked for. The child shares the caller's
memory copy-on-write, so ``fn`` may close over large arrays.
"""

from __future__ import annotations

import os
import pickle
import signal
import threading
import time
from collections.abc import Callable
from typing import Generic, NoReturn, TypeVar, cast

T = TypeVar("T")
#: Seconds a cancelled child has to unwind after SIGTERM before it is killed.
CANCEL_GRACE = 10.0


def can_fork() -> bool:
    """True where ``os.fork`` exists and this process runs a single Python thread."""
    return hasattr(os, "fork") and threading.active_count() == 1


class ForkedCall(Generic[T]):
    """``fn()`` running in a child process (or deferred to :meth:`result` where forking is unsafe)."""

    def __init__(self, fn: Callable[[], T], pid: int | None, read_fd: int | None) -> None:
        self._fn, self.pid, self._fd = fn, pid, read_fd

    def result(self) -> T:
        """The call's result; its exception is raised here. Waits for the child."""
        if self.pid is None:
            return self._fn()
        chunks = []
        try:
            while data := os.read(self._fd, 1 << 16):  # type: ignore[arg-type]
                chunks.append(data)
        finally:
            self._reap()
        outcome = pickle.loads(b"".join(chunks)) if chunks else None
        if isinstance(outcome, _Failed):
            raise outcome.exc
        if not isinstance(outcome, _Done):
            raise RuntimeError(f"the child process of {getattr(self._fn, '__name__', 'a call')} ended with status "
                               f"{self._status} and no result")
        return cast(T, outcome.value)  # the child pickled fn()'s own result

    def cancel(self, grace: float = CANCEL_GRACE) -> None:
        """Stop the child (the caller failed): SIGTERM, which the child turns into KeyboardInterrupt (it
        unwinds, removing its half-written files), SIGKILL if it is still there after ``grace`` s; then reap
        it. Nothing to do for a deferred call."""
        if self.pid is None:
            return
        try:
            os.kill(self.pid, signal.SIGTERM)
            deadline = time.monotonic() + grace
            while os.waitpid(self.pid, os.WNOHANG) == (0, 0):
                if time.monotonic() > deadline:
                    os.kill(self.pid, signal.SIGKILL)
                    break
                time.sleep(0.01)
            else:  # reaped above
                self.pid = None
        except (ProcessLookupError, ChildProcessError):
            self.pid = None
        self._reap()

    def _reap(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self.pid is not None:
            _, status = os.waitpid(self.pid, 0)
            self._status = os.waitstatus_to_exitcode(status)
            self.pid = None
            self._fn = _gone

    _status: int | None = None


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _gone() -> NoReturn:
    raise RuntimeError("the forked call's result was already collected")


class _Done:
    def __init__(self, value: object) -> None:
        self.value = value


class _Failed:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def start(fn: Callable[[], T]) -> ForkedCall[T]:
    """Run ``fn()`` in a forked child when :func:`can_fork`, else when :meth:`ForkedCall.result` is asked."""
    if not can_fork():
        return ForkedCall(fn, None, None)
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never return into the caller's code, never run its cleanup
        code = 0
        try:
            # SIGTERM (cancel) unwinds the call, whatever handler the parent had installed
            signal.signal(signal.SIGTERM, _interrupt)
            os.close(read_fd)
            try:
                outcome: object = _Done(fn())
            except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
                code = 1
                try:
                    pickle.loads(pickle.dumps(exc))  # it must come back whole in the parent
                    outcome = _Failed(exc)
                except Exception:  # noqa: BLE001 - an exception that does not pickle: its text
                    outcome = _Failed(RuntimeError(f"{type(exc).__name__}: {exc}"))
            view = memoryview(pickle.dumps(outcome))
            while view:
                view = view[os.write(write_fd, view):]
        finally:
            os._exit(code)
    os.close(write_fd)
    return ForkedCall(fn, pid, read_fd)
