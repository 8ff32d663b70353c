"""Run some sinks in a forked child process beside the others (for :func:`~fto_fmi.analysis.sinks.write_all`).

Matplotlib holds the GIL for most of a figure, so the figures run in threads beside the tables and the
overlay (whose writers release it only between small steps) slow every thread down; in a child forked
after the analysis they get a core of their own and share the analysis' memory copy-on-write. The fork, the
hand-back of the files or the exception and the cancel are :mod:`fto_fmi.forked_call`'s; forking is safe
only from a single-threaded process, which :func:`can_fork` says (otherwise the caller runs the sinks in
threads).
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from ..forked_call import ForkedCall, can_fork
from ..forked_call import start as start_call

if TYPE_CHECKING:
    from .compute import Analysis
    from .sinks import LogJob

__all__ = ["can_fork", "start"]


def start(modules: list[ModuleType], analysis: Analysis, folder: Path, job: LogJob) -> ForkedCall[list[list[str]]]:
    """A child running ``module.write(analysis, folder, job)`` for each module; its ``result()`` is the files
    each wrote (in the order given), its ``cancel()`` stops it (call only when :func:`can_fork`)."""
    def write() -> list[list[str]]:
        return [m.write(analysis, folder, job) for m in modules]
    write.__name__ = "the figures"
    return start_call(write)
