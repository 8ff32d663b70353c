"""``overlay.mcap``: the input with the estimates and events beside it, readable by ROS 2 tools."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from ... import __version__
from ...errors import LogError
from ...samples import JointSamples
from ..compute import read_report

if TYPE_CHECKING:
    from ...detect import Event
    from ..compute import Analysis
    from ..options import AnalyzeOptions
    from . import LogJob

FILE = "overlay.mcap"


#: JSON schema of the live recorder's ``/fto/events`` messages (the overlay writes them as CDR).
EVENT_SCHEMA: dict[str, object] = {
    "title": "fto_fmi/CollisionEvent",
    "type": "object",
    "properties": {
        "observer": {"type": "string"}, "joint": {"type": "string"}, "joint_index": {"type": "integer"},
        "level": {"type": "string", "enum": ["contact", "collision"]},
        "onset": {"type": "number", "description": "s, the log's t"},
        "end": {"type": ["number", "null"], "description": "s"},
        "duration": {"type": ["number", "null"], "description": "s"},
        "peak": {"type": "number", "description": "N·m"},
        "peak_time": {"type": "number", "description": "s"},
    },
}

#: Topic of the collision events in the overlay.
EVENTS_TOPIC = "/fto/events"

#: Chunk compression of the overlay: zstd with fast parameters chosen on these JointState records (10^6-sample
#: 2-DOF log, 4 MiB chunks): half the CPU of zstd level -3 and 1.15x smaller (the records repeat every
#: 107 bytes: a 1 MiB window, a hash table of 2^14 entries that stays in the cache, matches of 7 bytes or
#: more, a search step of 4); Foxglove, PlotJuggler and the mcap libraries read it (any zstd frame).
OVERLAY_COMPRESSION = "zstd"
#: zstd compression parameters of the overlay's chunks (``zstandard.ZstdCompressionParameters`` keywords).
OVERLAY_ZSTD_PARAMS: dict[str, int | str] = {"window_log": 20, "hash_log": 14, "chain_log": 14, "search_log": 1,
                                             "min_match": 7, "target_length": 4, "strategy": "fast"}
#: bytes of records per overlay chunk.
OVERLAY_CHUNK = 4 << 20


def estimate_topic(observer: str) -> str:
    """The overlay topic of an observer's estimate: ``/fto/<observer>/tau_ext``."""
    return f"/fto/{observer}/tau_ext"


class OverlayWriter:
    """``overlay.mcap`` written as the analysis goes (:func:`write_overlay` for what it holds): the input
    first (:meth:`copy_input` or :meth:`input_samples` chunk by chunk), the estimates chunk by chunk
    (:meth:`estimates`), the events and the metadata at the end (:meth:`finish`). Chunks: 4 MiB, zstd with
    :data:`OVERLAY_ZSTD_PARAMS`, no CRC (an overlay is a working file, rewritten at every analysis), no
    ``fsync`` before its rename (it is written into the log's staging folder, which is published whole by
    a rename, as every other output of the folder: flushing its ~100 MB to the disk first cost
    0.3–0.45 s of wall time on the benchmark log).
    As a context manager: an error inside the block leaves no file."""

    def __init__(self, target: Path) -> None:
        from ...logs.mcap_io import McapWriter

        self.writer = McapWriter(target, compression=OVERLAY_COMPRESSION, zstd_params=OVERLAY_ZSTD_PARAMS,
                                 chunk_size=OVERLAY_CHUNK, crc=False, durable=False)
        self._description_written = False

    def copy_input(self, source: Path, *, allow_truncated: bool, truncated: bool) -> dict[str, int]:
        """The input MCAP's messages and metadata, raw (an input that is itself an overlay: its old estimates
        and observer metadata left out); topic → messages copied. ``truncated``: the reader kept the
        complete records of a cut-off input (with ``allow_truncated``): so does the copy."""
        try:
            return self.writer.copy_from(source, skip_prefix="/fto/", skip_metadata=("fto_observers",))
        except LogError:
            # the scanner yields every complete record before it reports the cut: keep those
            if not (allow_truncated and truncated):
                raise
            return {}

    def input_samples(self, names: Sequence[str], stamp_ns: np.ndarray, log_ns: np.ndarray, q: np.ndarray,
                      qd: np.ndarray, tau: np.ndarray, reference: np.ndarray | None,
                      description: str | None = None) -> None:
        """Joint states as read (``/joint_states``, ``/ground_truth/tau_ext``) on their stamps and log times
        (ns); the robot description once, at the first sample's log time."""
        from ...logs.joint_states import GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC

        w = self.writer
        w.write_joint_states(JOINT_STATES_TOPIC, stamp_ns, names, q, qd, tau, log_times_ns=log_ns)
        if reference is not None:
            w.write_joint_states(GROUND_TRUTH_TOPIC, stamp_ns, names, np.zeros((len(stamp_ns), 0)), None,
                                 reference, log_times_ns=log_ns)
        if description is not None and not self._description_written and len(log_ns):
            w.write_string(ROBOT_DESCRIPTION_TOPIC, int(log_ns[0]), description)
            self._description_written = True

    def estimates(self, names: Sequence[str], stamp_ns: np.ndarray, log_ns: np.ndarray,
                  tau_ext: Mapping[str, np.ndarray]) -> None:
        """``/fto/<observer>/tau_ext`` (JointState, effort = τ̂_ext [m, n] N·m) of the samples at those
        stamps and log times (ns); the records' time fields computed once for every observer."""
        from ...logs.mcap_io import joint_state_clocks

        empty = np.zeros((len(stamp_ns), 0))
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        log_ns = np.asarray(log_ns, dtype=np.int64).reshape(-1)
        clocks = joint_state_clocks(stamp_ns, log_ns) if len(tau_ext) > 1 and stamp_ns.shape == log_ns.shape else None
        for name, tau in tau_ext.items():
            self.writer.write_joint_states(estimate_topic(name), stamp_ns, names, empty, None, tau,
                                           log_times_ns=log_ns, clocks=clocks)

    def finish(self, events: Sequence[tuple[str, Event, int, int]], params: Mapping[str, Mapping[str, object]],
               thresholds: Mapping[str, dict[str, object] | None], backend: str) -> None:
        """The events (observer, event, stamp and log time of its onset sample in ns; in onset order), one
        ``/fto/events`` message each, batch-encoded; the metadata ``fto_observers``; close the file."""
        from ...logs import cdr
        from .overlay_events import collision_event_payloads

        def num(x: float | None) -> float:
            return math.nan if x is None else float(x)

        w = self.writer
        if events:
            cid = w._topic_channel(EVENTS_TOPIC, cdr.COLLISION_EVENT, "ros2msg", cdr.COLLISION_EVENT_MSGDEF.encode(),
                                   "cdr")
            payloads = collision_event_payloads(
                [stamp for _n, _ev, stamp, _log in events],
                [(name, ev.joint_name, ev.joint, ev.level) for name, ev, _s, _log in events],
                np.array([(ev.onset, num(ev.end), num(ev.duration), ev.peak, ev.peak_time)
                          for _n, ev, _s, _log in events], dtype=np.float64).reshape(len(events), 5))
            w.write_messages(cid, np.array([log for *_x, log in events], dtype=np.int64), payloads)
        meta = {name: json.dumps(dict(p), sort_keys=True) for name, p in params.items()}
        for name, thr in thresholds.items():
            if thr is not None:
                meta[f"{name}.thresholds"] = json.dumps(thr)
        meta["backend"] = backend
        meta["fto_fmi_version"] = __version__
        w.add_metadata("fto_observers", meta)
        w.close()

    def __enter__(self) -> OverlayWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            self.writer.abort()


def copies_input(source: Path | None, decompressed: bool) -> bool:
    """Whether the overlay copies the input raw: a single MCAP file whose messages were not compressed one
    by one (rosbag2's message compression is decompressed and written as read)."""
    return source is not None and source.is_file() and source.suffix.lower() == ".mcap" and not decompressed


def write_overlay(analysis: Analysis, source: Path | None, target: Path,
                  allow_truncated: bool = False) -> dict[str, int]:
    """``overlay.mcap``, readable by ROS 2 tools (every channel CDR with a ros2msg schema, so rosbags and
    ``ros2 bag`` open it like a bag): the input — a single MCAP's messages and metadata copied raw, for
    other inputs the joint states as read (``/joint_states``, ``/ground_truth/tau_ext``, on the input's
    log times and header stamps) — plus ``/fto/<observer>/tau_ext`` as JointState (effort = τ̂_ext in N·m)
    with each input sample's log time and header stamp, one ``/fto/events`` message
    (:data:`~fto_fmi.logs.cdr.COLLISION_EVENT`) per event at its onset sample's times, and the observer
    parameters and thresholds as the metadata record ``fto_observers``. Returns topic → messages copied
    from an MCAP input. With ``allow_truncated`` a cut-off input is copied up to its last complete record
    (as the reader read it)."""
    from ...logs.assemble import T0_KEY
    from ...logs.joint_states import clock_times
    from ...logs.mcap_io import seconds_to_ns

    s = analysis.samples
    t0_ns = int(s.meta.get(T0_KEY, 0))  # type: ignore[call-overload]
    clocks = clock_times(s)
    if clocks is None:
        log_ns = stamp_ns = seconds_to_ns(s.t, t0_ns)
    else:
        log_ns, stamp_ns = clocks
    copied: dict[str, int] = {}
    counters = analysis.summary.read_report.counters
    with OverlayWriter(target) as out:
        if copies_input(source, bool(counters.get("messages_decompressed"))):
            assert source is not None
            copied = out.copy_input(source, allow_truncated=allow_truncated, truncated=_was_truncated(s))
        else:
            description = s.meta.get("robot_description")
            out.input_samples(s.joint_names, stamp_ns, log_ns, s.q, s.qd, s.tau, s.tau_ext_ref,
                              description if isinstance(description, str) else None)
        out.estimates(s.joint_names, stamp_ns, log_ns, analysis.estimates.tau_ext)
        events = [(name, ev) for name, det in analysis.detections.items() for ev in det.events]
        events.sort(key=lambda item: (item[1].onset_index, item[0]))
        out.finish([(name, ev, int(stamp_ns[ev.onset_index]), int(log_ns[ev.onset_index])) for name, ev in events],
                   analysis.estimates.params,
                   {name: det.thresholds.describe(s.joint_names) if det.thresholds is not None else None
                    for name, det in analysis.detections.items()},
                   analysis.summary.backend)
    return copied


def _was_truncated(samples: JointSamples) -> bool:
    return bool(read_report(samples).counters.get("truncated"))


def wanted(options: AnalyzeOptions) -> bool:
    """Unless ``--no-overlay``."""
    return options.overlay


def write(analysis: Analysis, folder: Path, job: LogJob) -> list[str]:
    """The overlay of the analysis beside its input."""
    write_overlay(analysis, job.source, folder / FILE, job.options.allow_truncated)
    return [FILE]
