"""Several logs: one task per log — in this process, in local worker processes (``jobs``), or on a Dask
cluster (:mod:`fto_fmi.analysis.distributed`, imported only then) — then ``OUT/summary.json`` and the fleet
outputs (:mod:`fto_fmi.analysis.fleet`). With ``resume`` a log whose outputs are complete and were made from
the same input bytes with the same options is not analysed again."""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import FtoError, ParameterError
from .compute import one_thread_each
from .log import analyze_log
from .options import AnalyzeOptions, Progress
from .progress import StageListener
from .store import PROCESS_LOCAL, OutputRoot, input_size, input_stamp, protocol
from .summary import LogSummary, dump_json

#: Suffixes of log files, left out of output folder names ("robot.mcap.zstd" → "robot/").
LOG_SUFFIXES = frozenset({".mcap", ".zstd", ".zst", ".db3", ".log", ".asc", ".blf", ".trc", ".gz", ".csv",
                          ".parquet", ".pq"})


def _bare(path: Path) -> tuple[str, str]:
    """(the name without its log suffixes, those suffixes joined by "_" without dots): "a.mcap.zstd" →
    ("a", "mcap_zstd")."""
    name = path.name
    removed: list[str] = []
    while Path(name).suffix.lower() in LOG_SUFFIXES and Path(name).stem:
        removed.insert(0, Path(name).suffix[1:])
        name = Path(name).stem
    return name, "_".join(removed)


def log_names(paths: Sequence[str | Path]) -> list[str]:
    """A distinct output folder name per log, never looking like a file: the name without its log
    suffixes ("collision/"); where those clash, the suffixes after an underscore ("collision_mcap/",
    "collision_log/"); then -2, -3…"""
    files = [_bare(Path(os.fspath(p).rstrip("/"))) for p in paths]
    bare = [b for b, _ in files]
    names = [b if bare.count(b) == 1 or not suffix else f"{b}_{suffix}" for b, suffix in files]
    taken: set[str] = set()
    out = []
    for nm in names:
        candidate, k = nm, 1
        while candidate in taken:  # also steps over a file whose own name looks like "<stem>-2"
            k += 1
            candidate = f"{nm}-{k}"
        taken.add(candidate)
        out.append(candidate)
    return out


@dataclass
class LogOutcome:
    """One log's result: its summary, or the one-line error that stopped it; ``resumed``: found complete
    from an earlier run, not analysed again."""

    path: str
    name: str
    summary: LogSummary | None = None
    error: str | None = None
    resumed: bool = False


@dataclass(frozen=True)
class LogTask:
    """One log to analyse (picklable: it travels to worker processes and Dask workers)."""

    path: str
    out: str
    name: str
    options: AnalyzeOptions


@dataclass
class FailedLog:
    """A log that could not be analysed, with its one-line error."""

    log: str
    error: str


@dataclass
class BatchSummary:
    """``OUT/summary.json``: the options, every log's summary in the order given, the failures."""

    fto_fmi_version: str
    options: dict[str, object]
    logs: list[LogSummary]
    failed: list[FailedLog] = field(default_factory=list)
    #: logs found complete and not analysed again (``--resume``)
    resumed: list[str] = field(default_factory=list)
    #: fleet.parquet, events.parquet, fleet.png as written
    fleet_outputs: list[str] = field(default_factory=list)


def run_task(task: LogTask) -> LogOutcome:
    """Analyse one log in a worker process of a pool; an :class:`FtoError` becomes the outcome's one-line
    error. The pool keeps the cores busy with one log per worker, so the log's writers run one after the
    other in the worker (``threads=False``: no sink threads, no forked figures competing with the other
    workers; nor compute threads: :func:`~fto_fmi.analysis.compute.one_thread_each`)."""
    try:
        with one_thread_each():
            return LogOutcome(task.path, task.name, analyze_log(task.path, task.out, task.name, task.options,
                                                                threads=False))
    except FtoError as exc:
        return LogOutcome(task.path, task.name, error=str(exc))


#: Modules a forkserver imports once for all workers (what a job needs besides this module).
WORKER_PRELOAD: tuple[str, ...] = ("fto_fmi.analysis", "fto_fmi.logs")

#: ...and when the jobs draw figures (matplotlib's import alone is ~0.6–1 s of CPU: not paid without plots).
FIGURE_PRELOAD: tuple[str, ...] = ("fto_fmi.plots", "matplotlib.figure", "matplotlib.backends.backend_agg")


def _pool_context(mp: Any, figures: bool = True) -> Any:
    """``fork`` while this process has a single thread (instant workers that share the imports), else a
    ``forkserver`` with the job's modules preloaded (forking a threaded process is unsafe); ``figures``:
    the jobs draw figures, preload matplotlib too."""
    import threading

    preload = [*WORKER_PRELOAD, *(FIGURE_PRELOAD if figures else ())]
    if threading.active_count() == 1 and "fork" in mp.get_all_start_methods():
        for name in preload:  # imported once here, inherited by every worker
            importlib.import_module(name)
        return mp.get_context("fork")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(preload)
    return ctx


def run_in_processes(tasks: Sequence[LogTask], jobs: int) -> Iterator[LogOutcome]:
    """The outcomes of ``tasks`` run in ``jobs`` local worker processes, in completion order."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    figures = any(task.options.plots for task in tasks)
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=_pool_context(mp, figures)) as pool:
        futures = [pool.submit(run_task, task) for task in tasks]
        for fut in as_completed(futures):
            yield fut.result()


def _check_positive(value: object, option: str) -> None:
    if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
        raise ParameterError(f"{option} must be a positive integer, got {value!r}")


def analyze_logs(paths: Sequence[str | Path], out_root: str | Path, options: AnalyzeOptions, jobs: int = 1,
                 on_done: Callable[[LogOutcome], None] | None = None,
                 progress: Progress | None = None, on_read: Progress | None = None,
                 raise_errors: bool = False, resume: bool = False, scheduler: str | None = None,
                 workers: int | None = None, stages: StageListener | None = None) -> BatchSummary:
    """Analyse every log, write ``out_root/summary.json`` and the fleet outputs, return the batch summary.

    Where: ``scheduler`` (a Dask scheduler's address, ``tcp://HOST:PORT``) or ``workers`` (a local Dask
    cluster of that many worker processes), else ``jobs`` local processes (1: this process).
    ``on_done`` hears each finished log (in completion order); ``on_read`` and ``progress`` hear each
    log's samples read and estimated, ``stages`` each log's stages (read, estimate, write; only in this
    process: see :mod:`fto_fmi.analysis.progress`). The combined summary lists the logs in the
    order given, whatever ran them. A log that fails is listed under ``failed`` with its one-line
    error (``raise_errors``: raise it instead, in this process, for a traceback).
    """
    _check_positive(jobs, "--jobs")
    _check_positive(workers, "--workers")
    if scheduler is not None and workers is not None:
        raise ParameterError("give --scheduler (a running cluster) or --workers (a local one), not both")
    root = OutputRoot(out_root)
    root.prepare()
    inputs = [os.fspath(p) for p in paths]
    names = log_names(inputs)
    tasks = [LogTask(p, root.url, nm, options) for p, nm in zip(inputs, names, strict=True)]
    outcomes: dict[str, LogOutcome] = {}

    def finished(res: LogOutcome) -> None:
        outcomes[res.name] = res
        if on_done:
            on_done(res)

    if resume:
        fingerprint = options.fingerprint()
        todo = []
        for task in tasks:
            # hashed only where an output made with these options is there to compare with
            done = root.completed(task.name, functools.partial(input_stamp, task.path), fingerprint,
                                  size=input_size(task.path))
            if done is None:
                todo.append(task)
            else:
                finished(LogOutcome(task.path, task.name, done, resumed=True))
        tasks = todo
    for res in _run(tasks, root, jobs, scheduler, workers, progress, on_read, raise_errors, stages):
        finished(res)
    ordered = [outcomes[nm] for nm in names]
    combined = BatchSummary(
        fto_fmi_version=__version__, options=options.describe(),
        logs=[o.summary for o in ordered if o.summary is not None],
        failed=[FailedLog(o.path, o.error) for o in ordered if o.error is not None],
        resumed=[o.name for o in ordered if o.resumed])
    from .fleet import write_fleet

    combined.fleet_outputs = write_fleet(root, combined.logs, plots=options.plots)
    if options.report:
        from ..report import INDEX_NAME, render_index

        root.write_text(INDEX_NAME, render_index([(o.name, o.summary.to_dict()) for o in ordered
                                                  if o.summary is not None],
                                                 {o.path: str(o.error) for o in ordered if o.error is not None}))
        combined.fleet_outputs.append(INDEX_NAME)
    root.write_text("summary.json", dump_json(combined))
    return combined


def _run(tasks: Sequence[LogTask], root: OutputRoot, jobs: int, scheduler: str | None, workers: int | None,
         progress: Progress | None, on_read: Progress | None, raise_errors: bool,
         stages: StageListener | None = None) -> Iterable[LogOutcome]:
    """The outcomes of the tasks, in completion order, on the chosen executor."""
    if not tasks:
        return []
    local_only = [t.path for t in tasks if protocol(t.path) in PROCESS_LOCAL]
    if root.process_local and (scheduler is not None or workers is not None or (jobs > 1 and len(tasks) > 1)):
        raise ParameterError(f"--out {root.url}: lives in this process's memory only; other processes "
                             "cannot write there (use a folder or object storage, or --jobs 1)")
    if local_only and scheduler is None and workers is None and jobs > 1 and len(tasks) > 1:
        raise ParameterError(f"log {local_only[0]}: lives in this process's memory only; worker processes "
                             "cannot read it (use --jobs 1, or --workers, which sends its bytes)")
    if scheduler is not None or workers is not None:
        from .distributed import run_on_dask  # the only place Dask is imported

        return run_on_dask(tasks, root, scheduler=scheduler, workers=workers)
    if jobs > 1 and len(tasks) > 1 and not raise_errors:
        return run_in_processes(tasks, jobs)
    return _run_here(tasks, progress, on_read, raise_errors, stages)


def _run_here(tasks: Sequence[LogTask], progress: Progress | None, on_read: Progress | None,
              raise_errors: bool, stages: StageListener | None = None) -> Iterator[LogOutcome]:
    if any(task.options.plots for task in tasks):
        from . import figure_preload

        figure_preload.start()
    for task in tasks:
        try:
            yield LogOutcome(task.path, task.name,
                             analyze_log(task.path, task.out, task.name, task.options, progress, on_read,
                                         stages=stages))
        except FtoError as exc:
            if raise_errors:
                raise
            yield LogOutcome(task.path, task.name, error=str(exc))
