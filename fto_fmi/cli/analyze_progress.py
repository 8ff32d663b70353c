"""``analyze``'s progress display: one tqdm bar through every stage of each log (read with the input's
size as total, estimate with the samples read, then the writers by name), under the bar of the logs when
there are several. Off (nothing printed, no polling) unless enabled: the CLI enables it only when stdout is
a terminal and ``--quiet`` is not given."""

from __future__ import annotations

import sys
import threading
from typing import Any

#: What the bar says in each stage of :mod:`fto_fmi.analysis.progress`.
STAGE_LABELS = {"read": "reading", "estimate": "estimating", "write": "writing"}


class NullBar:
    """A progress bar that draws nothing (what ``analyze`` uses when no bar is shown: tqdm not imported)."""

    def update(self, n: float = 1) -> None:
        """Nothing to draw."""

    def close(self) -> None:
        """Nothing to remove."""


class StageBar:
    """A :class:`~fto_fmi.analysis.progress.StageListener` drawing a tqdm bar on ``stream`` (stderr by
    default) at ``position`` (0: the top line). Thread-safe: the writers report from their threads."""

    def __init__(self, enabled: bool, stream: Any = None, position: int = 0) -> None:
        self.enabled = enabled
        self._lock = threading.Lock()
        self._log = ""
        self._finished: list[str] = []
        self._bar: Any = None
        self._stream = stream
        self._position = position

    def begin(self, log: str) -> None:
        """A log starts (its name prefixes the stage)."""
        with self._lock:
            self._log = log

    def stage(self, name: str, total: float | None, unit: str) -> None:
        """A stage starts: the bar restarts at 0 of ``total`` ``unit``."""
        if not self.enabled:
            return
        if total is not None and float(total).is_integer():
            total = int(total)  # "3/7 writers", not "3.0/7.0"
        with self._lock:
            self._finished = []
            label = STAGE_LABELS.get(name, name)
            desc = f"{self._log}: {label}" if self._log else label
            scale = unit != " writers"  # bytes and samples in k/M; writers counted one by one
            if self._bar is None:  # made at the first stage: nothing is drawn before
                from tqdm import tqdm  # imported on use: keeps ``--help`` fast

                tqdm.monitor_interval = 0  # no monitor thread (see cli._common.progress_bar)
                self._bar = tqdm(total=total, desc=desc, unit=unit, unit_scale=scale, file=self._stream or sys.stderr,
                                 position=self._position, leave=False, dynamic_ncols=True)
                return
            self._bar.set_description(desc, refresh=False)
            self._bar.set_postfix_str("", refresh=False)
            self._bar.unit = unit
            self._bar.unit_scale = scale
            self._bar.reset(total=total)

    def advance(self, done: float, note: str | None = None) -> None:
        """``done`` more units; ``note`` (a writer that ended) is listed after the bar."""
        if self._bar is None:
            return
        with self._lock:
            if note is not None:
                self._finished.append(note)
                self._bar.set_postfix_str("done: " + ", ".join(self._finished), refresh=False)
            self._bar.update(int(done) if float(done).is_integer() else done)
            if note is not None:
                self._bar.refresh()

    def close(self) -> None:
        """Remove the bar."""
        if self._bar is not None:
            self._bar.close()
