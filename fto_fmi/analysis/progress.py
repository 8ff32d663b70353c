"""What an analysis tells a progress display: the stage it is in, with a total, and the work done in it.

Library code never prints: :func:`~fto_fmi.analysis.log.analyze_log` calls a :class:`StageListener` (the
CLI's is a tqdm bar, :mod:`fto_fmi.cli.analyze_progress`). The stages of one log, in order:

- ``read`` — total: the input's size in bytes; done: the reader's position in the file, polled from
  ``/proc/self/fdinfo`` while it reads (Linux; elsewhere the stage completes at once when the read ends);
- ``estimate`` — total: the samples read; done: the samples every observer has run over;
- ``write`` — total: the writers (tables, events, overview, plots, overlay, report, summary); each
  finished writer is announced by name (they run side by side in threads).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

#: s between two looks at the reader's file position.
READ_POLL_S = 0.1


class StageListener(Protocol):
    """Hears the stages of one log's analysis (called from worker threads too: make it thread-safe)."""

    def begin(self, log: str) -> None:
        """A log starts (its output name)."""

    def stage(self, name: str, total: float | None, unit: str) -> None:
        """A stage starts: ``total`` units of work (``unit``: "B", " samples", " writers"); None: unknown."""

    def advance(self, done: float, note: str | None = None) -> None:
        """``done`` more units of the current stage are finished (``note``: e.g. the writer that ended)."""


def _reader_position(target: Path) -> int | None:
    """The file offset (bytes) of this process's first open descriptor on ``target``, None if none (or
    not Linux)."""
    try:
        fds = os.listdir("/proc/self/fd")
    except OSError:
        return None
    for fd in fds:
        try:
            if os.readlink(f"/proc/self/fd/{fd}") != str(target):
                continue
            with open(f"/proc/self/fdinfo/{fd}") as fh:
                for line in fh:
                    if line.startswith("pos:"):
                        return int(line.split()[1])
        except (OSError, ValueError):
            continue
    return None


@contextmanager
def watch_read(path: str | Path, listener: StageListener | None) -> Iterator[None]:
    """Run the body (the read of ``path``) as the ``read`` stage: total = the file's size (a folder: the
    sum of its files'), advanced as the reader's position in the file moves (polled every
    :data:`READ_POLL_S` s in a thread, stopped on exit), completed when the body ends."""
    if listener is None:
        yield
        return
    target = Path(path).resolve()
    if target.is_dir():
        files = [p for p in target.rglob("*") if p.is_file()]
        total = sum(p.stat().st_size for p in files)
        watched = max(files, key=lambda p: p.stat().st_size) if files else None
    else:
        total = target.stat().st_size if target.exists() else 0
        watched = target
    listener.stage("read", float(total) if total else None, "B")
    seen = [0]
    stop = threading.Event()

    def poll() -> None:
        while not stop.wait(READ_POLL_S):
            pos = _reader_position(watched) if watched is not None else None
            if pos is not None and seen[0] < pos <= total:
                listener.advance(float(pos - seen[0]))
                seen[0] = pos

    poller = threading.Thread(target=poll, name="fto-read-progress", daemon=True)
    poller.start()
    try:
        yield
    finally:
        stop.set()
        poller.join()
    if total > seen[0]:
        listener.advance(float(total - seen[0]))
