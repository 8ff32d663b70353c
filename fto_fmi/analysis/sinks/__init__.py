"""The outputs of one log, one module per output: a new output is one module and one line in :data:`SINKS`.

Each sink module has ``wanted(options) -> bool`` and ``write(analysis, folder, job) -> list[str]`` (the file
names it wrote into ``folder``, a local temporary folder that is published whole afterwards, see
:mod:`fto_fmi.analysis.store`). ``summary.json`` is written last, by :func:`fto_fmi.analysis.log.write_outputs`,
since it lists the others.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..compute import Analysis
    from ..options import AnalyzeOptions


@dataclass(frozen=True)
class LogJob:
    """What a sink needs besides the analysis: the input (local path, None for in-memory samples), the
    label of plots and the options."""

    source: Path | None
    label: str
    options: AnalyzeOptions


#: The sink modules, in the order their files are listed in summary.json.
SINKS: tuple[str, ...] = ("tables", "events", "overview", "plots", "overlay")


def sink_module(name: str) -> ModuleType:
    """The module of the sink ``name`` (imported on use: plots pull in matplotlib, the overlay mcap)."""
    return importlib.import_module(f"{__name__}.{name}")


def wanted_sinks(options: AnalyzeOptions) -> list[ModuleType]:
    """The sink modules the options ask for, in :data:`SINKS` order."""
    modules = [sink_module(name) for name in SINKS]
    return [m for m in modules if m.wanted(options)]


def sink_name(module: ModuleType) -> str:
    """The sink's name: its module's last part ("tables", "plots"...)."""
    return module.__name__.rsplit(".", 1)[-1]


#: Sinks that draw figures: matplotlib holds the GIL, so where it can they run in a forked child process.
FIGURE_SINKS = frozenset({"overview", "plots"})


def write_all(analysis: Analysis, folder: Path, job: LogJob, threads: bool = True,
              on_sink: Callable[[str], None] | None = None, fork: bool = True) -> list[str]:
    """Run every wanted sink into ``folder``; return the files written, in :data:`SINKS` order.

    With ``threads`` the sinks run side by side in threads (the Parquet/CSV writers, lz4 and PNG
    compression release the GIL) — the figures, with ``fork`` and a single-threaded process, in a forked
    child process instead (:mod:`fto_fmi.analysis.forked_sinks`); the first error is raised after all
    have stopped. ``on_sink(name)`` hears each sink that finished (from its thread)."""
    sinks = wanted_sinks(job.options)
    files: dict[str, list[str]] = {}

    def run(module: ModuleType) -> None:
        files[sink_name(module)] = module.write(analysis, folder, job)
        if on_sink is not None:
            on_sink(sink_name(module))

    if not threads or len(sinks) < 2:
        for m in sinks:
            run(m)
        return [f for m in sinks for f in files[sink_name(m)]]
    from .. import figure_preload
    from ..forked_sinks import can_fork, start

    figure_preload.wait()  # forking is safe only once the import thread has ended

    away = [m for m in sinks if sink_name(m) in FIGURE_SINKS] if fork and can_fork() else []
    here = [m for m in sinks if m not in away]
    child = start(away, analysis, folder, job) if away and here else None
    if child is None:
        here = sinks
    try:
        _run_in_threads(run, here)
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    if child is not None:
        for m, written in zip(away, child.result(), strict=True):
            files[sink_name(m)] = written
            if on_sink is not None:
                on_sink(sink_name(m))
    return [f for m in sinks for f in files[sink_name(m)]]


def _run_in_threads(run: Callable[[ModuleType], None], sinks: list[ModuleType]) -> None:
    """``run(sink)`` for every sink, side by side in threads; the first error is raised after all ended."""
    if len(sinks) < 2:
        for m in sinks:
            run(m)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(sinks), thread_name_prefix="fto-sink") as pool:
        futures = [pool.submit(run, m) for m in sinks]
        errors = [f.exception() for f in futures]
    for exc in errors:
        if exc is not None:
            raise exc
