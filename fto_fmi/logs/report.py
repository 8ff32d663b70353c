"""ReadReport: what a reader skipped, dropped or derived, attached as ``JointSamples.meta["read_report"]``.

Tolerable damage (a duplicate timestamp, a frame of an unknown CAN id, a dropped cycle, a derived velocity)
is never silent: the reader counts it here under a stable key and, the first time, adds one warning line.
The CLI prints the warnings; ``analyze`` copies :meth:`ReadReport.as_dict` into its summary.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

#: Warnings kept per report (the counters keep counting past it).
MAX_WARNINGS = 50


@dataclass
class ReadReport:
    """Counters (key → count) and one-line warnings of one read of one file."""

    source: str = "<memory>"
    counters: Counter[str] = field(default_factory=Counter)
    warnings: list[str] = field(default_factory=list)
    info: dict[str, object] = field(default_factory=dict)

    def count(self, key: str, n: int = 1, warning: str | None = None) -> None:
        """Add ``n`` to counter ``key``; the first time the key is counted, record ``warning`` too."""
        if n <= 0:
            return
        first = key not in self.counters
        self.counters[key] += n
        if first and warning is not None:
            self.warn(warning)

    def warn(self, message: str) -> None:
        """Record a one-line warning (``source: message``); at most :data:`MAX_WARNINGS` are kept."""
        if len(self.warnings) < MAX_WARNINGS:
            self.warnings.append(f"{self.source}: {message}")

    def __getitem__(self, key: str) -> int:
        return int(self.counters.get(key, 0))

    def as_dict(self) -> dict[str, object]:
        """JSON-ready: ``{"source", "counters", "warnings", "info"}``."""
        return {"source": self.source, "counters": dict(sorted(self.counters.items())),
                "warnings": list(self.warnings), "info": dict(self.info)}
