"""The live run's events in time order: detection events with their real peak, and the listener's notes.

A detection event is listed once, at its onset, with its end, duration and peak — the signed τ̂ of largest
|τ̂| over the whole event (N·m), exactly as the batch detector reports it (:func:`fto_fmi.detect.detect`,
``analyze``'s ``events.csv``); an event still on when the run ended has ``open: true``, no end, and the
peak over the part that was heard. The listener's notes (observer resets after a gap, a time jump or an arm
restart, lag warnings, joint timeouts, implausible signals, error frames) are interleaved by their time.
Times are s since the run's first cycle.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from ..detect import LEVELS

#: Kind of a detection row of the timeline (every other row keeps the kind of its note).
DETECTION = "detection"


def event_timeline(notes: Iterable[Mapping[str, Any]],
                   detections: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows in time order (s); ties: notes before detections, then by joint and level.

    ``notes``: the listener's notes (``{"t": s, "kind": …}``; its detection onset/end notes only give each
    event its ``reliable`` flag, whether it was raised while the listener lagged behind the bus);
    ``detections``: :meth:`fto_fmi.detect.Event.to_dict` of every event (closed and open)."""
    reliable: dict[tuple[int, str, int], bool] = {}
    rows: list[dict[str, Any]] = []
    for note in notes:
        if note.get("kind") == DETECTION:
            if note.get("phase") == "onset":
                key = (int(note["joint"]), str(note["level"]), int(note["onset_index"]))
                reliable[key] = bool(note.get("reliable", True))
            continue
        rows.append(dict(note))
    for ev in detections:
        key = (int(ev["joint"]), str(ev["level"]), int(ev["onset_index"]))
        rows.append({"t": float(ev["onset"]), "kind": DETECTION, "joint": int(ev["joint"]),
                     "joint_name": ev["joint_name"], "level": ev["level"], "onset": float(ev["onset"]),
                     "end": None if ev["end"] is None else float(ev["end"]),
                     "duration": None if ev["end"] is None else float(ev["end"]) - float(ev["onset"]),
                     "peak": float(ev["peak"]), "peak_time": float(ev["peak_time"]),
                     "open": ev["end"] is None, "reliable": reliable.get(key, True)})

    def order(row: Mapping[str, Any]) -> tuple[float, int, int, int]:
        if row["kind"] == DETECTION:
            return float(row["t"]), 1, int(row["joint"]), LEVELS.index(str(row["level"]))
        return float(row["t"]), 0, 0, 0

    rows.sort(key=order)  # stable: notes of the same time keep the order they were noted in
    return rows
