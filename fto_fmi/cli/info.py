"""``fto-fmi info``: what is in a log — topics or frames, types, counts, rates, time span, joints found.

MCAP: every channel (topic, message type, encoding, messages, rate, time span, QoS) and metadata records.
rosbag2 folders and .db3 files, like ``ros2 bag info``: storage, files, duration, start and end, topics
with type, count, rate and offered QoS (latched = transient-local).
CAN logs: frames per ID (standard/extended, FD) with count, rate, the DBC message and which joint-map field
uses it; unknown = not in the DBC; error and remote frames.
Tables: columns and rows. Then, for every format, the joint states as ``analyze`` would read them:
joint names, samples, span, rate, whether a reference torque is present, and the reader's warnings.
"""

from __future__ import annotations

import argparse
import sys
from datetime import UTC
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import FtoError
from ._common import add_log_arguments, add_result_options, emit, existing_files, format_table

if TYPE_CHECKING:
    from ..samples import JointSamples


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``info``."""
    p = sub.add_parser("info", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="MCAP, rosbag2 folder or .db3, CAN log or CSV/Parquet file")
    add_log_arguments(p)
    add_result_options(p, "each log's description (one JSON line per log)")
    p.set_defaults(func=run)


def describe_joints(path: Path, topic: str | None, joint_map: str | None,
                    allow_truncated: bool = False, clock: str = "auto",
                    max_gap: float | None = None, dbc: str | None = None) -> dict[str, Any]:
    """The joint states as ``analyze`` reads them (or the reason they cannot be read)."""
    from ..logs import open_log
    from ..plausibility import check_record

    try:
        s = check_record(open_log(str(path), topic=topic, joint_map=joint_map, dbc=dbc,
                                  allow_truncated=allow_truncated,
                                  clock=None if clock == "auto" else clock, max_gap=max_gap))
    except FtoError as exc:
        return {"error": str(exc)}
    return joint_states_info(s)


def joint_states_info(s: JointSamples) -> dict[str, Any]:
    """What ``info`` tells of joint states read and checked (``check_record``): joints, samples, span (s),
    rate (Hz), reference, topic, the reader's counters and warnings."""
    from ..analysis import read_report_dict

    dt = np.diff(s.t)
    rep = read_report_dict(s)
    return {"joints": list(s.joint_names), "samples": len(s), "start_s": float(s.t[0]),
            "end_s": float(s.t[-1]), "duration_s": s.duration,
            "rate_hz": float(1.0 / np.median(dt)) if dt.size else None,
            "reference": s.tau_ext_ref is not None, "topic": s.meta.get("topic"),
            "counters": rep.get("counters", {}), "warnings": rep.get("warnings", [])}


def describe_log(path: str | Path, topic: str | None = None, joint_map: str | None = None,
                 allow_truncated: bool = False, clock: str = "auto", max_gap: float | None = None,
                 dbc: str | None = None, joint_states: dict[str, Any] | None = None) -> dict[str, Any]:
    """Everything ``info`` shows about one log, as JSON-ready data. ``joint_states``: their description when
    the caller has read them already with these options (:func:`joint_states_info`, or ``{"error": ...}``);
    by default they are read here (:func:`describe_joints`)."""
    from ..logs.registry import ReadOptions, check_not_lfs_pointer, format_for

    p = Path(path)
    check_not_lfs_pointer(p)
    fmt = format_for(p)
    out = fmt.describer(p, ReadOptions(topic=topic, joint_map=joint_map, dbc=dbc, allow_truncated=allow_truncated))
    size = sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() else p.stat().st_size
    return {"file": str(p), "bytes": size, **out,
            "joint_states": (describe_joints(p, topic, joint_map, allow_truncated, clock, max_gap, dbc)
                             if joint_states is None else joint_states)}


def _clock(t: float) -> str:
    """A log time (s): as UTC date and time when it is an absolute (epoch) clock, else in s."""
    if t > 1e8:  # after 1973: an epoch clock, not time since boot or since the first sample
        from datetime import datetime

        return datetime.fromtimestamp(t, tz=UTC).isoformat(timespec="milliseconds")
    return f"{t:.6f} s"


def _qos(q: dict[str, Any] | None) -> str:
    if not q:
        return "-"
    return f"{q['reliability']}, {q['durability']}" + (" (latched)" if q.get("latched") else "")


def _rate(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f} Hz"


def format_info(info: dict[str, Any]) -> str:
    """The text ``info`` prints for one log."""
    lines = [f"{info['file']}  ({info['format']}, {info['bytes'] / 1e6:.2f} MB)"]
    if "duration_s" in info:
        lines.append(f"  time span: {_clock(info['start_s'])} .. {_clock(info['end_s'])} "
                     f"({info['duration_s']:.3f} s)")
    if info["format"] in ("mcap", "rosbag2"):
        if info["format"] == "rosbag2":
            comp = info["compression"]
            lines.append(f"  storage: {info['storage']}; files: "
                         + ", ".join(f"{f['file']} ({f['bytes'] / 1e6:.2f} MB)" for f in info["files"])
                         + (f"; compression: {comp['format']} per {comp['mode']}" if comp["mode"] else "")
                         + (f"; messages: {info['messages']}" if info.get("messages") is not None else ""))
        rows: list[list[str]] = [["topic", "type", "encoding", "messages", "rate", "QoS"]]
        rows += [[str(t["topic"]), str(t["type"]), str(t["encoding"]), str(t["messages"]), _rate(t.get("rate_hz")),
                  _qos(t.get("qos"))] for t in info["topics"]]
        lines += format_table(rows)
        if info["metadata"]:
            lines.append(f"  metadata records: {', '.join(info['metadata'])}")
    elif info["format"] == "can":
        from ..can.describe import format_can_info

        lines += format_can_info(info)
    else:
        lines.append(f"  rows: {info['rows']}; columns: {', '.join(info['columns'])}")
    for w in info.get("warnings", []):
        lines.append(f"  warning: {w}")
    js = info["joint_states"]
    if "error" in js:
        lines.append(f"  joint states: not readable: {js['error']}")
    else:
        lines.append(f"  joint states{' on ' + str(js['topic']) if js.get('topic') else ''}: "
                     f"{len(js['joints'])} joints ({', '.join(js['joints'])}), {js['samples']} samples, "
                     f"{js['duration_s']:.3f} s at {_rate(js['rate_hz'])}, reference torque: "
                     f"{'yes' if js['reference'] else 'no'}")
        counters = {k: v for k, v in js["counters"].items() if v}
        if counters:
            lines.append("  reader counts: " + ", ".join(f"{k} {v}" for k, v in counters.items()))
        for w in js["warnings"]:
            lines.append(f"  warning: {w}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Describe every log given; a log that cannot be read is one error line, the others still shown;
    a log described but whose joint states cannot be read also counts as failed (exit 2 if any failed,
    like ``analyze``)."""
    failed = 0
    for k, name in enumerate(args.logs):
        try:
            (path,) = existing_files([name])
            info = describe_log(path, args.topic, args.joint_map, args.allow_truncated, args.clock,
                                getattr(args, "max_gap", None), args.dbc)
        except FtoError as exc:
            if len(args.logs) == 1 or args.debug:
                raise
            failed += 1
            print(f"fto-fmi info: error: {exc}", file=sys.stderr)
            continue
        emit(args, ("\n" if k and not args.json else "") + format_info(info), info)
        unreadable = info["joint_states"].get("error")
        if unreadable:  # described, but not what analyze needs: a failure, as analyze would fail on it
            failed += 1
            print(f"fto-fmi info: error: {name}: joint states not readable: {unreadable}", file=sys.stderr)
    return 2 if failed else 0
