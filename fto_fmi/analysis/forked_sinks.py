"""Run some sinks in forked child processes beside the others (for :func:`~fto_fmi.analysis.sinks.write_all`).

Matplotlib holds the GIL for most of a figure, so the figures run in threads beside the tables and the
overlay (whose writers release it only between small steps) slow every thread down; in children forked
after the analysis (one per figure sink) they get cores of their own and share the analysis' memory
copy-on-write. The fork, the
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


class ForkedSinks:
    """The children running the figure sinks, one per sink (:func:`start`): ``result()`` is the files each
    wrote, in the order given (the first error raised after every child was waited for), ``cancel()`` stops
    them all."""

    def __init__(self, calls: list[ForkedCall[list[str]]]) -> None:
        self._calls = calls

    def result(self) -> list[list[str]]:
        """The files each sink wrote; a child's error is raised once all have ended."""
        files: list[list[str]] = []
        error: BaseException | None = None
        for call in self._calls:
            try:
                files.append(call.result())
            except BaseException as exc:  # noqa: BLE001 - raised below, after the other children
                error = error or exc
                files.append([])
        if error is not None:
            raise error
        return files

    def cancel(self) -> None:
        """Stop every child."""
        for call in self._calls:
            call.cancel()


def start(modules: list[ModuleType], analysis: Analysis, folder: Path, job: LogJob) -> ForkedSinks:
    """A child per module running ``module.write(analysis, folder, job)``, side by side (the overview and
    the joint figures draw on the two cores at once: a figure's CPU is the same in either child, so the
    wall time falls and the CPU time does not grow; each child keeps its own figures for reuse, and the
    joint figures, which reuse each other's, stay in one child). Its ``result()`` is the files each wrote
    (in the order given), its ``cancel()`` stops them (call only when :func:`can_fork`)."""
    calls = []
    for module in modules:
        def write(module: ModuleType = module) -> list[str]:
            return module.write(analysis, folder, job)  # type: ignore[no-any-return]
        write.__name__ = f"the {module.__name__.rsplit('.', 1)[-1]} figures"
        calls.append(start_call(write))
    return ForkedSinks(calls)
