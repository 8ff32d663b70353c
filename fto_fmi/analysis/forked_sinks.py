"""Run some sinks in a forked child process beside the others (for :func:`~fto_fmi.analysis.sinks.write_all`).

Matplotlib holds the GIL for most of a figure, so the figures run in threads beside the tables and the
overlay (whose writers release it only between small steps) slow every thread down; in a child forked
after the analysis they get a core of their own and share the analysis' memory copy-on-write. Forking is
safe only from a single-threaded process: :func:`can_fork` says when (otherwise the caller runs the sinks in
threads). The child never returns into the caller's code: it writes its files, reports the files or the
exception (pickled) through a pipe and leaves with ``os._exit``.
"""

from __future__ import annotations

import os
import pickle
import signal
import threading
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .compute import Analysis
    from .sinks import LogJob


def can_fork() -> bool:
    """True where ``os.fork`` exists and this process runs a single thread."""
    return hasattr(os, "fork") and threading.active_count() == 1


@dataclass
class ForkedSinks:
    """Sinks running in a child process; :meth:`result` waits for them."""

    pid: int
    read_fd: int
    modules: list[ModuleType]

    def result(self) -> list[list[str]]:
        """The files each sink wrote (in the order given); the child's exception is raised here."""
        chunks = []
        try:
            while True:
                data = os.read(self.read_fd, 1 << 16)
                if not data:
                    break
                chunks.append(data)
        finally:
            os.close(self.read_fd)
            _, status = os.waitpid(self.pid, 0)
        payload = b"".join(chunks)
        outcome = pickle.loads(payload) if payload else None
        if isinstance(outcome, BaseException):
            raise outcome
        if not isinstance(outcome, list) or os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"the figures' process ended with status {os.waitstatus_to_exitcode(status)} "
                               "and no result")
        return outcome

    def kill(self) -> None:
        """Stop the child (the caller failed) and reap it."""
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.close(self.read_fd)
        os.waitpid(self.pid, 0)


def start(modules: list[ModuleType], analysis: Analysis, folder: Path, job: LogJob) -> ForkedSinks:
    """Fork a child that runs ``module.write(analysis, folder, job)`` for each module (call only when
    :func:`can_fork`)."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never return, never run the parent's cleanup
        code = 0
        try:
            os.close(read_fd)
            try:
                outcome: object = [m.write(analysis, folder, job) for m in modules]
            except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
                code = 1
                try:
                    pickle.loads(pickle.dumps(exc))  # it must come back whole in the parent
                    outcome = exc
                except Exception:  # noqa: BLE001 - an exception that does not pickle: its text
                    outcome = RuntimeError(f"{type(exc).__name__}: {exc}")
            data = pickle.dumps(outcome)
            view = memoryview(data)
            while view:
                view = view[os.write(write_fd, view):]
        finally:
            os._exit(code)
    os.close(write_fd)
    return ForkedSinks(pid, read_fd, modules)
