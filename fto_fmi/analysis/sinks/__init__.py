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


def write_all(analysis: Analysis, folder: Path, job: LogJob, threads: bool = True,
              on_sink: Callable[[str], None] | None = None) -> list[str]:
    """Run every wanted sink into ``folder``; return the files written, in :data:`SINKS` order.

    With ``threads`` the sinks run side by side in threads (the Parquet/CSV writers, lz4 and PNG
    compression release the GIL); the first error is raised after all have stopped. ``on_sink(name)``
    hears each sink that finished (from its thread)."""
    sinks = wanted_sinks(job.options)

    def run(module: ModuleType) -> list[str]:
        files: list[str] = module.write(analysis, folder, job)
        if on_sink is not None:
            on_sink(sink_name(module))
        return files

    if not threads or len(sinks) < 2:
        return [f for m in sinks for f in run(m)]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(sinks), thread_name_prefix="fto-sink") as pool:
        futures = [pool.submit(run, m) for m in sinks]
        errors = [f.exception() for f in futures]
    for exc in errors:
        if exc is not None:
            raise exc
    return [f for fut in futures for f in fut.result()]
