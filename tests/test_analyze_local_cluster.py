"""``--workers N``'s local Dask cluster: its workers run without Dask's per-task overhead that a batch of logs
does not need (statistical profiler, GIL monitor) and with glibc's allocator set as ``analyze`` sets it."""

from __future__ import annotations

import os

import pytest

distributed = pytest.importorskip("distributed")


def _worker_settings() -> tuple[object, object, str | None, str | None]:
    import dask

    return (dask.config.get("distributed.worker.profile.enabled"),
            dask.config.get("distributed.admin.system-monitor.gil.enabled"),
            os.environ.get("MALLOC_MMAP_THRESHOLD_"), os.environ.get("MALLOC_TRIM_THRESHOLD_"))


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
    finally:
        cluster.close()
    assert settings == (False, False, str(MMAP_THRESHOLD), str(TRIM_THRESHOLD))
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")


def test_the_allocator_settings_apply_on_glibc() -> None:
    from fto_fmi.analysis.memory import return_freed_memory

    libc = os.confstr("CS_GNU_LIBC_VERSION") if hasattr(os, "confstr") else None
    if not libc:
        pytest.skip("not glibc: return_freed_memory is a no-op there")
    assert return_freed_memory() is True
