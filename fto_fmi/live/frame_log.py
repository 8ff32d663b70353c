"""``listen --log-frames FILE``: every frame heard, written as a python-can log (as ``can.logger`` does).

The format follows the file's suffix, as python-can's :func:`can.Logger` chooses it: ``.asc``, ``.blf``,
``.csv``, ``.db``, ``.log`` (candump), ``.mf4`` (needs asammdf), ``.trc``, ``.txt``, and the text formats
also gzip-compressed (``.asc.gz`` …). The writer writes to a temporary file beside the target; :meth:`close`
stops it (python-can's writers finish their file only then, e.g. BLF's header and last container) and
renames it onto the target, :meth:`abort` stops it and removes it, so a reader never meets a half-written
log. Frames are written with the timestamps the interface gave them (s).

:meth:`write` is a receiver for a ``can.Notifier`` (a plain callable: the Notifier's ``stop()``, called on
every reconnect, must not finish the file). A writer that fails (disk full) is not a bus fault: the error
is kept, writing stops, and :meth:`close` removes the file and raises it as a :class:`~fto_fmi.errors.LogError`.
"""

from __future__ import annotations

import os
import secrets
import threading
from pathlib import Path

import can

from ..errors import LogError, ParameterError

#: What python-can writes (the suffixes of :func:`can.Logger`); the text ones also with ``.gz``.
SUFFIXES: tuple[str, ...] = (".asc", ".blf", ".csv", ".db", ".log", ".mf4", ".trc", ".txt")
#: Formats python-can cannot gzip (binary containers).
NO_GZIP: tuple[str, ...] = (".blf", ".db", ".mf4")


def format_suffixes(path: str | os.PathLike[str]) -> tuple[str, ...]:
    """The suffixes that choose the format: ``(".blf",)``, ``(".asc", ".gz")``; ParameterError otherwise."""
    name = Path(path).name
    parts = [s.lower() for s in Path(name).suffixes]
    listed = ", ".join(SUFFIXES)
    if not parts:
        raise ParameterError(f"--log-frames {path}: no suffix; python-can writes {listed} (text ones also .gz)")
    if parts[-1] == ".gz":
        if len(parts) < 2 or parts[-2] not in SUFFIXES or parts[-2] in NO_GZIP:
            raise ParameterError(f"--log-frames {path}: python-can gzips only its text formats "
                                 f"({', '.join(s for s in SUFFIXES if s not in NO_GZIP)}), e.g. run.asc.gz")
        return parts[-2], parts[-1]
    if parts[-1] not in SUFFIXES:
        raise ParameterError(f"--log-frames {path}: python-can has no writer for {parts[-1]!r}; it writes "
                             f"{listed} (text ones also .gz)")
    return (parts[-1],)


class FrameLog:
    """Frames → a python-can log at ``path``, finished atomically (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.suffixes = format_suffixes(self.path)
        if self.path.is_dir():
            raise ParameterError(f"--log-frames {self.path}: is a folder; give a file name")
        # a name without other dots: python-can reads the format from the last suffix (the last two for .gz)
        self._tmp = self.path.parent / f".fto-frames-{secrets.token_hex(6)}{''.join(self.suffixes)}"
        try:
            self._writer = can.Logger(self._tmp)
        except Exception as exc:  # noqa: BLE001 - e.g. .mf4 without asammdf, an unwritable folder
            self._tmp.unlink(missing_ok=True)
            why = f"{type(exc).__name__}: {exc}".strip().splitlines()[0]
            raise ParameterError(f"--log-frames {self.path}: python-can cannot write it ({why})") from None
        self.frames = 0
        self.error: str | None = None
        self._lock = threading.Lock()
        self._open = True

    def write(self, msg: can.Message) -> None:
        """One frame heard (on the Notifier's thread); never raises."""
        with self._lock:
            if not self._open or self.error is not None:
                return
            try:
                self._writer.on_message_received(msg)
                self.frames += 1
            except Exception as exc:  # noqa: BLE001 - a failing writer must not look like a bus fault
                self.error = f"{type(exc).__name__}: {exc}"

    def close(self) -> Path:
        """Finish the file and put it at ``path``; LogError (file removed) if writing failed."""
        with self._lock:
            if not self._open:
                return self.path
            self._open = False
            try:
                self._writer.stop()
            except Exception as exc:  # noqa: BLE001 - e.g. the disk filled up on the last flush
                self.error = self.error or f"{type(exc).__name__}: {exc}"
            if self.error is not None:
                self._tmp.unlink(missing_ok=True)
                raise LogError(f"--log-frames {self.path}: writing failed after {self.frames} frames "
                                    f"({self.error}); nothing written")
            os.replace(self._tmp, self.path)
            return self.path

    def abort(self) -> None:
        """Stop writing and remove the temporary file (the target is left as it was)."""
        with self._lock:
            if not self._open:
                return
            self._open = False
            try:
                self._writer.stop()
            except Exception:  # noqa: BLE001 - the file goes anyway
                pass
            self._tmp.unlink(missing_ok=True)

    def describe(self) -> dict[str, object]:
        """For the summary: path, format and frames written."""
        return {"path": str(self.path), "format": "".join(self.suffixes), "frames": self.frames,
                "error": self.error}
