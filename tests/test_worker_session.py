"""``--workers N``: each local Dask worker process leads a session of its own (so the kernel's per-session
CPU sharing gives every worker its share, as the workers of a real cluster get), and still ends with the
cluster."""

from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path

import pytest

from fto_fmi.analysis.worker_session import own_session

distributed = pytest.importorskip("distributed")


def _autogroup(pid: int) -> str | None:
    """The process's scheduler autogroup ("/autogroup-N nice K"), None where the kernel has none."""
    try:
        fields = Path(f"/proc/{pid}/autogroup").read_text().split()
    except OSError:
        return None
    return fields[0] if fields else None  # empty where autogrouping is compiled in but off


def _where(_: object = None) -> tuple[int, int, str | None]:
    return os.getpid(), os.getsid(0), _autogroup(os.getpid())


def _child(conn: object) -> None:
    before = _where()
    moved = own_session()
    again = own_session()  # a session leader cannot start another: stays where it is
    conn.send((before, moved, again, _where()))  # type: ignore[attr-defined]


@pytest.mark.skipif(not hasattr(os, "setsid"), reason="no sessions on this platform")
def test_own_session_moves_a_process_to_a_session_and_autogroup_of_its_own() -> None:
    ctx = multiprocessing.get_context("fork")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_child, args=(there,))
    proc.start()
    assert here.poll(30), "the child did not answer"
    before, moved, again, after = here.recv()
    proc.join(10)
    pid, sid, group = after
    assert moved and not again and before[1] == os.getsid(0) and sid == pid != os.getsid(0)
    if group is not None:  # autogrouping kernel: a new session is a new group
        assert before[2] == _autogroup(os.getpid()) and group != before[2]


def test_local_cluster_workers_each_lead_a_session_and_end_with_it() -> None:
    from fto_fmi.analysis.distributed import local_cluster

    cluster = local_cluster(2)
    try:
        with distributed.Client(cluster) as client:
            found = list(client.run(_where).values())
    finally:
        cluster.close()
    assert len(found) == 2
    for pid, sid, group in found:
        assert sid == pid != os.getsid(0)
        if group is not None:
            assert group != _autogroup(os.getpid())
    assert len({sid for _p, sid, _g in found}) == 2
    deadline = time.monotonic() + 30
    alive = [pid for pid, _s, _g in found]
    while alive and time.monotonic() < deadline:
        alive = [pid for pid in alive if Path(f"/proc/{pid}").exists() and
                 "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()]
        time.sleep(0.1)
    assert not alive, f"workers {alive} outlived their cluster"
