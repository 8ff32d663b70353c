"""Logs on a Dask cluster: one task per log, results as each log finishes (imported only for
``--scheduler`` / ``--workers``; nothing else in the package imports Dask).

- ``scheduler``: the address of a running cluster (``tcp://HOST:PORT``); its workers must reach the inputs
  and ``--out`` (object storage, or a folder every machine mounts). ``workers``: a local cluster of that
  many worker processes (one thread each), bound to 127.0.0.1, no dashboard. A client this process already
  holds for that scheduler (e.g. a notebook's) is used, not a second connection per batch.
- A worker lost mid-log: the scheduler runs the log again on another worker (up to Dask's
  ``distributed.scheduler.allowed-failures`` times, then the log is listed as failed). Outputs are
  published atomically per log under the log's own name, so a log done twice is written twice and counted
  once.
- Inputs that live in this process's memory only (``memory://``) cannot be read by a worker: their bytes
  travel with the task (inside the task, not scattered, so a lost worker loses no data) and the worker
  analyses a temporary copy, in its own Dask folder (``local_directory``: a worker killed mid-log leaves
  the copy there, and Dask removes a dead worker's folder when the next worker starts beside it); the
  summary names the original URL.
"""

from __future__ import annotations

import shutil
import tempfile
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from ..errors import FtoError, ParameterError
from .batch import LogOutcome, LogTask
from .compute import one_thread_each
from .log import analyze_log
from .memory import MMAP_THRESHOLD, TRIM_THRESHOLD
from .store import PROCESS_LOCAL, OutputRoot, display_name, filesystem, protocol
from .worker_session import WORKER_PRELOAD

#: Seconds to wait for the scheduler when connecting.
CONNECT_TIMEOUT = 30


def run_payload_task(task: LogTask, payload: bytes | None) -> LogOutcome:
    """The worker's side of one log: analyse ``task.path`` (or, with ``payload``, a temporary file of
    those bytes named like it); an :class:`FtoError` becomes the outcome's one-line error."""
    tmp: Path | None = None
    try:
        path = task.path
        if payload is not None:
            tmp = Path(tempfile.mkdtemp(prefix="fto-dask-input.", dir=_worker_folder()))
            local = tmp / display_name(task.path)
            local.write_bytes(payload)
            path = str(local)
        # one log per worker thread: the cluster keeps the cores busy, so the log's writers run one after
        # the other here (no sink threads, no forked figures), and so do its observers, detection and
        # scores, instead of competing with the other workers
        with one_thread_each():
            summary = analyze_log(path, task.out, task.name, task.options, as_log=task.path, threads=False)
        return LogOutcome(task.path, task.name, summary)
    except FtoError as exc:
        return LogOutcome(task.path, task.name, error=str(exc))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _worker_folder() -> str | None:
    """The folder of the Dask worker running this task, None outside a worker (the system's temporary
    folder then)."""
    from dask.distributed import get_worker

    try:
        folder: str = get_worker().local_directory
    except ValueError:  # no worker: called in this process
        return None
    return folder


def _payload(path: str) -> bytes | None:
    """The input's bytes when only this process can read it (``memory://``), else None."""
    if protocol(path) not in PROCESS_LOCAL:
        return None
    fs, inner = filesystem(path)
    if fs.isdir(inner):
        raise ParameterError(f"log {path}: a folder in this process's memory cannot be sent to Dask workers; "
                             "put it on storage the workers reach")
    data: bytes = fs.cat_file(inner)
    return data


def running_client(scheduler: str) -> Any:
    """The Dask client this process already holds for ``scheduler`` (e.g. a notebook's), None if none: used
    as it is (no second connection and handshake per batch), and left open."""
    from dask.distributed import Client

    try:
        client = Client.current(allow_global=True)
    except ValueError:
        return None
    if client.status != "running" or getattr(client.scheduler, "address", None) != scheduler:
        return None
    return client


def _client(scheduler: str | None, workers: int | None) -> tuple[Any, Any, bool]:
    """(client, local cluster or None, whether the client is ours to close)."""
    from dask.distributed import Client

    if scheduler is not None:
        held = running_client(scheduler)
        if held is not None:
            return held, None, False
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT), None, True
        except (OSError, TimeoutError) as exc:
            raise ParameterError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    cluster = local_cluster(workers or 1)
    return Client(cluster), cluster, True


#: Dask settings of the local cluster's workers: no statistical profiler (it samples the analysing
#: thread's stack every 10 ms, holding the GIL) and no GIL contention monitor — per-log overhead that a
#: batch of logs does not need (the cluster has no dashboard to show them); the periodic housekeeping of
#: the scheduler, the nannies and the workers slowed to what a batch of second-long tasks needs (Dask's
#: defaults — an event-loop health tick every 20 ms, a psutil system sample every 0.5 s, a memory check
#: every 0.1 s, the active memory manager every 2 s, the cluster's repr every 0.5 s — cost an idle
#: 2-worker cluster 12 % of a core here, 2 % so; memory limits are still enforced, at most 1 s late); no work
#: stealing (its 100 ms balancing tick in the scheduler, i.e. in the client's process beside the workers,
#: has nothing to move: the scheduler queues the logs and hands each worker the next as one ends); and
#: glibc's allocator set as ``analyze`` sets it (:mod:`fto_fmi.analysis.memory`) instead of Dask's default
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which also pins the mmap threshold at 128 KiB: every array above it
#: mapped and unmapped anew, 15 % more CPU per log here.
LOCAL_WORKER_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.active-memory-manager.start": False,
    "distributed.scheduler.work-stealing": False,
    "distributed.deploy.cluster-repr-interval": "10s",
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": TRIM_THRESHOLD,
    "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_": MMAP_THRESHOLD,
}


def local_cluster(workers: int) -> Any:
    """A local Dask cluster of ``workers`` processes (one thread each, each in a session of its own: see
    :mod:`fto_fmi.analysis.worker_session`), bound to 127.0.0.1, no dashboard, with
    :data:`LOCAL_WORKER_CONFIG`."""
    import dask
    from dask.distributed import LocalCluster

    with dask.config.set(LOCAL_WORKER_CONFIG):
        # the scheduler's HTTP server (health, metrics) on a port the OS picks, not a fixed 8787 that a second
        # cluster on the machine would find taken
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
                            preload=[WORKER_PRELOAD])


def run_on_dask(tasks: Sequence[LogTask], root: OutputRoot, *, scheduler: str | None = None,
                workers: int | None = None) -> Iterator[LogOutcome]:
    """The outcomes of ``tasks`` on a Dask cluster, in completion order (see the module docstring)."""
    if root.process_local:
        raise ParameterError(f"--out {root.url}: lives in this process's memory only; Dask workers cannot "
                             "write there")
    payloads = [_payload(t.path) for t in tasks]
    client, cluster, owned = _client(scheduler, workers)
    try:
        from dask.distributed import as_completed

        run = uuid.uuid4().hex[:8]
        # every log in one message to the scheduler (one graph update, not one per log)
        submitted = client.map(run_payload_task, list(tasks), payloads, pure=False,
                               key=[f"fto-analyze-{run}-{k}" for k in range(len(tasks))])
        futures = dict(zip(submitted, tasks, strict=True))
        # each result fetched by the client's event loop as its log ends (not one more call into the loop
        # from this thread per log, after it ends)
        for fut, result in as_completed(futures, with_results=True, raise_errors=False):
            task = futures[fut]
            if isinstance(result, LogOutcome):
                yield result
                continue
            # a failed task: (type, exception, traceback) — e.g. KilledWorker: the log failed on every try
            exc = result[1] if isinstance(result, tuple) and len(result) == 3 else result
            yield LogOutcome(task.path, task.name, error=f"{task.path}: {type(exc).__name__}: {exc}")
    finally:
        if owned:
            client.close()
        if cluster is not None:
            cluster.close()
