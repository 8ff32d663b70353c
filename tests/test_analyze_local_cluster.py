"""``--workers N``'s local Dask cluster: its workers run without Dask's per-task overhead that a batch of logs
does not need (statistical profiler, GIL monitor, fast housekeeping ticks) and with glibc's allocator set as
``analyze`` sets it."""

from __future__ import annotations

import os

import pytest

distributed = pytest.importorskip("distributed")


def _worker_settings() -> tuple[object, ...]:
    import dask

    return (dask.config.get("distributed.worker.profile.enabled"),
            dask.config.get("distributed.admin.system-monitor.gil.enabled"),
            os.environ.get("MALLOC_MMAP_THRESHOLD_"), os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            dask.config.get("distributed.admin.tick.interval"),
            dask.config.get("distributed.worker.memory.monitor-interval"),
            os.environ.get("OPENBLAS_NUM_THREADS"))


def test_local_cluster_workers_have_the_batch_settings() -> None:
    from fto_fmi.analysis.distributed import local_cluster
    from fto_fmi.analysis.memory import MMAP_THRESHOLD, TRIM_THRESHOLD

    cluster = local_cluster(1)
    try:
        with distributed.Client(cluster) as client:
            (settings,) = client.run(_worker_settings).values()
        # the scheduler's HTTP server: loopback, on a port the OS picked (a fixed 8787 clashes between runs)
        http = {sock.getsockname()[:2] for sock in cluster.scheduler.http_server._sockets.values()}
        assert http and all(host == "127.0.0.1" and port != 8787 for host, port in http), http
        assert not cluster.scheduler.extensions["amm"].running  # results are small, never replicated
        assert "stealing" not in cluster.scheduler.extensions  # the scheduler queues the logs: nothing to steal
    finally:
        cluster.close()
    # housekeeping slowed to once a second (Dask's 20 ms tick and 100 ms memory check cost an idle cluster
    # 12 % of a core); one BLAS thread per worker (Dask's own default, kept)
    assert settings == (False, False, str(MMAP_THRESHOLD), str(TRIM_THRESHOLD), "1s", "1s", "1")
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")


def test_the_allocator_settings_apply_on_glibc() -> None:
    from fto_fmi.analysis.memory import return_freed_memory

    libc = os.confstr("CS_GNU_LIBC_VERSION") if hasattr(os, "confstr") else None
    if not libc:
        pytest.skip("not glibc: return_freed_memory is a no-op there")
    assert return_freed_memory() is True


def test_a_batch_worker_writes_a_logs_outputs_in_its_own_thread(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """In a pool worker or a Dask worker the other logs keep the cores busy: every sink of a log runs in the
    task's thread and process (no sink threads, no forked figures), and the outputs are complete."""
    import threading

    from fleet_support import csv_log_bytes

    from fto_fmi.analysis import AnalyzeOptions
    from fto_fmi.analysis.batch import LogTask, run_task
    from fto_fmi.analysis.distributed import run_payload_task
    from fto_fmi.analysis.sinks import SINKS, sink_module

    seen: list[tuple[str, int, int]] = []
    for name in SINKS:
        module = sink_module(name)
        original = module.write

        def spy(analysis, folder, job, _name=name, _original=original):  # type: ignore[no-untyped-def]
            seen.append((_name, threading.get_ident(), os.getpid()))
            return _original(analysis, folder, job)
        monkeypatch.setattr(module, "write", spy)
    log = tmp_path / "robot-a" / "log.csv"
    log.parent.mkdir()
    log.write_bytes(csv_log_bytes(seed=3))
    here = (threading.get_ident(), os.getpid())
    for k, runner in enumerate((lambda t: run_task(t), lambda t: run_payload_task(t, None))):
        seen.clear()
        task = LogTask(str(log), str(tmp_path / "out"), f"log{k}", AnalyzeOptions(observers=("FTO",)))
        outcome = runner(task)
        assert outcome.error is None and outcome.summary is not None
        assert {name for name, _, _ in seen} == {n for n in SINKS if sink_module(n).wanted(task.options)}
        assert all((ident, pid) == here for _, ident, pid in seen), seen
        assert set(outcome.summary.outputs) <= {p.name for p in (tmp_path / "out" / f"log{k}").iterdir()}
