"""CAN log files through python-can's readers, guarded: every outcome is frames or one LogError line.

Formats by suffix: candump ``.log``, Vector ``.asc`` (read with absolute timestamps, like every other
format), ``.blf``, ``.trc``, python-can ``.csv`` (header ``timestamp,arbitration_id,...``), each optionally
``.gz``. Guards around the readers:

- what they log while skipping records goes to a counter (``skipped``, with the first message), not to
  stderr;
- a reader that stops advancing — the same position yielded twice, or :data:`STUCK_LIMIT` log records in a
  row without a frame (python-can's BLF reader loops for ever on an object of size 0) — is an error;
- a timestamp that is not finite or outside ±:data:`MAX_ABS_TIME` s (what int64 nanoseconds hold) is an
  error naming the frame;
- whatever else a reader raises (``struct.error``, ``ValueError``, …) is an error naming the frame after
  which it stands.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import LogError

SUFFIXES = (".log", ".asc", ".blf", ".trc", ".csv")
CAN_CSV_HEADER = "timestamp,arbitration_id"
#: Largest |timestamp| (s) accepted: int64 nanoseconds reach 9.22e9 s (year 2262).
MAX_ABS_TIME = 9.2e9
#: Log records a reader may emit in a row without producing a frame before it counts as stuck.
STUCK_LIMIT = 10_000


def base_suffix(path: str | Path) -> str:
    """The format suffix, ignoring a trailing ``.gz``: ``x.log.gz`` → ``.log``."""
    p = Path(path)
    suffixes = [s.lower() for s in p.suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
    return suffixes[-1] if suffixes else ""


def is_can_csv(path: str | Path) -> bool:
    """True if a ``.csv`` file is a python-can CAN log (its header starts ``timestamp,arbitration_id``)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline().strip().replace(" ", "").startswith(CAN_CSV_HEADER)
    except OSError:
        return False


class _Stuck(Exception):
    """Raised from the log handler inside a reader that logs without advancing."""


class _ReaderLog(logging.Handler):
    """Counts what python-can's readers log (a skipped record each, e.g. TRC lines they cannot parse) and
    stops a reader that logs :data:`STUCK_LIMIT` times in a row without producing a frame."""

    #: what the readers say when they drop a record (TRC logs some at INFO level)
    MARKERS = ("Failed to parse", "Unsupported type", "could not", "invalid", "Unknown")

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.count = 0
        self.first: str | None = None
        self.in_a_row = 0

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if record.levelno >= logging.WARNING or any(m in message for m in self.MARKERS):
            self.count += 1
            self.in_a_row += 1
            if self.first is None:
                self.first = message
            if self.in_a_row >= STUCK_LIMIT:
                raise _Stuck(message)

    def handleError(self, record: logging.LogRecord) -> None:  # noqa: N802 - logging's name
        """Never print logging's own tracebacks."""


@contextmanager
def _capture() -> Iterator[_ReaderLog]:
    logger = logging.getLogger("can")
    handler = _ReaderLog()
    propagate, level = logger.propagate, logger.level
    logger.addHandler(handler)
    logger.propagate = False
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
        logger.setLevel(level)


def first_line(exc: BaseException) -> str:
    """The first line of an exception's text (a library's message may span several)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else ""


def _open_reader(path: Path) -> Any:
    """python-can's reader class for the format suffix, opened here (not through ``can.LogReader``, which
    scans every installed distribution's entry points for reader plugins, ~35 ms of CPU per file, although a
    plugin never replaces a built-in suffix). A ``.gz`` is decompressed here too: ``can.LogReader`` passes
    no options to a gzipped file's reader (an ``.asc.gz`` would come back with relative timestamps, unlike
    its ``.asc``) and refuses a name of more than two suffixes (``run.2026-12-17.asc.gz``)."""
    import gzip

    from can.io.generic import TextIOMessageReader
    from can.io.player import MESSAGE_READERS

    suffix = base_suffix(path)
    kwargs: dict[str, Any] = {}
    if suffix == ".asc":
        kwargs["relative_timestamp"] = False
    # (typed Any: python-can declares the base reader's file as a path, its readers take open files too)
    reader_type: Any = MESSAGE_READERS.get(suffix) if suffix in SUFFIXES else None
    if reader_type is None:
        raise LogError(f"{path}: not a CAN log suffix python-can reads here ({', '.join(SUFFIXES)}, each "
                       "optionally .gz)")
    try:
        if path.suffix.lower() != ".gz":
            return reader_type(file=path, **kwargs)
        text = issubclass(reader_type, TextIOMessageReader)
        return reader_type(gzip.open(path, mode="rt" if text else "rb"), **kwargs)
    except FileNotFoundError:
        raise LogError(f"{path}: file not found") from None
    except Exception as exc:  # noqa: BLE001 - python-can readers raise struct.error, BLFParseError, ...
        raise LogError(f"{path}: cannot open as a {suffix} CAN log ({type(exc).__name__}: "
                       f"{first_line(exc)})") from None


def _position(reader: Any) -> tuple[int, int] | None:
    """Where a BLF reader stands (file offset, offset in the current container); None for other readers."""
    inner = getattr(reader, "_pos", None)
    fh = getattr(reader, "file", None)
    if inner is None or fh is None:
        return None
    try:
        return (int(fh.tell()), int(inner))
    except (OSError, ValueError):
        return None


class CanLogFile:
    """One CAN log file: iterate :meth:`frames` (python-can messages); afterwards ``skipped`` records the
    reader dropped, the first of their messages in ``first_skipped``, and ``frames_read``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.skipped = 0
        self.first_skipped: str | None = None
        self.frames_read = 0

    def frames(self) -> Iterator[Any]:
        """The frames in file order; LogError on damage (see the module docstring)."""
        path = self.path
        with _capture() as log:
            reader = _open_reader(path)
            last_pos: tuple[int, int] | None = None
            try:
                for msg in reader:
                    log.in_a_row = 0
                    pos = _position(reader)
                    if pos is not None and last_pos is not None and pos <= last_pos:
                        raise _Stuck(f"the reader returned to offset {pos[1]} of a container")
                    last_pos = pos
                    t = msg.timestamp
                    if not (isinstance(t, int | float) and math.isfinite(t) and abs(t) <= MAX_ABS_TIME):
                        raise LogError(f"{path}: frame {self.frames_read + 1}: timestamp {t!r} s is outside "
                                       f"what a log clock holds (finite, |t| <= {MAX_ABS_TIME:.3g} s); the log "
                                       "is damaged")
                    self.frames_read += 1
                    yield msg
            except LogError:
                raise
            except _Stuck as exc:
                raise LogError(f"{path}: the {base_suffix(path)} reader stopped advancing after frame "
                               f"{self.frames_read} ({exc}); the log is damaged") from None
            except Exception as exc:  # noqa: BLE001 - python-can readers raise ValueError/struct.error/...
                raise LogError(f"{path}: cannot parse the record after frame {self.frames_read} "
                               f"({type(exc).__name__}: {first_line(exc)}); the log is damaged or not in the "
                               "format its suffix says") from None
            finally:
                self.skipped, self.first_skipped = log.count, log.first
                stop = getattr(reader, "stop", None)
                if stop is not None:
                    try:
                        stop()
                    except Exception:  # noqa: BLE001 - closing a damaged file may fail again
                        pass
