"""Whether the reads of this context decompress MCAP chunks in worker threads (:data:`~fto_fmi.logs.mcap_scan.
READ_THREADS`) or in line.

The workers take the decompression and much of the decoding off the reading thread: a wall-time gain when
a core is idle, paid for in CPU (~0.1–0.3 s more per 10^6-sample log: chunks handed between threads, the
decoded head start copied once more). Where every core is already busy — a batch or Dask worker analysing
logs side by side with the others (:func:`fto_fmi.analysis.compute.one_thread_each`) — the workers only
cost; there reads run in line (the same items, arrays and errors either way).
"""

from __future__ import annotations

import contextvars
from collections.abc import Iterator
from contextlib import contextmanager

_IN_LINE: contextvars.ContextVar[bool] = contextvars.ContextVar("fto_reads_in_line", default=False)


def read_threads(workers: int) -> int:
    """``workers`` (a reader's worker threads), or 0 inside :func:`reads_in_line`."""
    return 0 if _IN_LINE.get() else workers


@contextmanager
def reads_in_line() -> Iterator[None]:
    """Inside: the MCAP / rosbag2 reads of the calling thread (a context variable) use no worker threads."""
    token = _IN_LINE.set(True)
    try:
        yield
    finally:
        _IN_LINE.reset(token)


__all__ = ["read_threads", "reads_in_line"]
