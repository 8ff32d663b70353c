"""Reads inside :func:`fto_fmi.logs.read_threads.reads_in_line` (and so inside a batch worker's
:func:`~fto_fmi.analysis.compute.one_thread_each`) hand the MCAP scanner no worker threads, and give the same
samples as a read with workers; outside, the reader's READ_THREADS. The log is written with mcap_ros2's
writer (an independent writer), in small chunks so there are many to decompress."""

from __future__ import annotations

from pathlib import Path

import pytest

from fto_fmi.analysis.compute import one_thread_each
from fto_fmi.logs import mcap_io, read_mcap
from fto_fmi.logs.read_threads import read_threads, reads_in_line

N = 600


def _write(path: Path) -> Path:
    from mcap_ros2.writer import Writer as Ros2Writer

    from fto_fmi.logs import cdr

    with open(path, "wb") as fh:
        w = Ros2Writer(fh, chunk_size=4096)
        schema = w.register_msgdef(cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF)
        for k in range(N):
            t_ns = 1_700_000_000_000_000_000 + k * 1_000_000
            w.write_message("/joint_states", schema, {
                "header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": ""},
                "name": ["j1", "j2"], "position": [0.001 * k, -0.002 * k], "velocity": [1.0, -2.0],
                "effort": [0.5 + 0.01 * k, -0.25]}, log_time=t_ns)
        w.finish()
    return path


def test_read_threads_follow_the_context() -> None:
    assert read_threads(2) == 2
    with reads_in_line():
        assert read_threads(2) == 0
        with one_thread_each():
            assert read_threads(2) == 0
        assert read_threads(2) == 0
    assert read_threads(2) == 2
    with one_thread_each():
        assert read_threads(3) == 0
    assert read_threads(3) == 3


def test_reads_in_line_use_no_workers_and_read_the_same(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _write(tmp_path / "log.mcap")
    seen: list[int] = []
    real = mcap_io.McapScanner

    def spy(*args: object, **kw: object) -> object:
        seen.append(int(kw.get("threads", 0)))  # type: ignore[call-overload]
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(mcap_io, "McapScanner", spy)
    monkeypatch.setattr(mcap_io, "READ_THREADS", 2)
    with_workers = read_mcap(path)
    with one_thread_each():
        in_line = read_mcap(path)
    assert seen == [2, 0]
    assert with_workers.t.size == in_line.t.size == N
    for name in ("t", "q", "qd", "tau"):
        assert getattr(with_workers, name).tobytes() == getattr(in_line, name).tobytes(), name
    for key in ("stamp_ns", "log_ns"):
        assert with_workers.meta["clock"][key].tobytes() == in_line.meta["clock"][key].tobytes(), key
