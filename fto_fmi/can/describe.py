"""What ``fto-fmi info`` shows about a CAN log: what a user needs to write (or check) a joint map.

Per frame ID — standard and extended apart, CAN FD marked — the frame count, rate, the DBC message (a
node-addressed one at the joint map's nodes too), and which joint-map fields use it. "Unknown" has one
meaning: an ID that is not in the DBC. Frames of DBC messages the joint map does not use are *unused*.
Times are absolute for every format (the ASC reader is asked for absolute stamps, like the others).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from ..errors import FtoError
from .dbc import load_dbc, show_id
from .joint_map import JointMap
from .logfile import CanLogFile


def _span(first: float, last: float, count: int) -> dict[str, float | None]:
    dur = last - first
    return {"start_s": first, "end_s": last, "duration_s": dur,
            "rate_hz": (count - 1) / dur if count > 1 and dur > 0 else None}


def _uses(jm: JointMap, db: Any) -> tuple[dict[tuple[int, bool], list[str]], str | None]:
    """(ID, extended?) → the joint-map fields it carries ("joint1 position [mux 1]", "sampling trigger"),
    and the reason when the map does not fit the DBC (then nothing is marked used)."""
    uses: dict[tuple[int, bool], list[str]] = {}
    try:
        for r in jm.resolve(db):
            mux = "" if r.source.mux is None else f" [mux {r.source.mux}]"
            uses.setdefault((r.source.frame_id, r.source.extended), []).append(
                f"{jm.joints[r.joint].name} {r.field}{mux}")
        if jm.sampling.trigger is not None:
            trig = jm.place(db, jm.sampling.trigger, "[sampling] trigger")
            uses.setdefault((trig.frame_id, trig.extended), []).append("sampling trigger")
    except FtoError as exc:
        return {}, str(exc)
    return uses, None


def describe_can_log(path: str | Path, joint_map: str | Path | JointMap | None = None,
                     dbc: str | Path | None = None) -> dict[str, Any]:
    """Frames per ID with counts, rates, DBC message and joint-map use; error/remote/FD counts; the span.
    ``dbc``: the DBC file decoding the frames (default: the joint map's, else the packaged arm DBC)."""
    path = Path(path)
    jm = joint_map if isinstance(joint_map, JointMap) else (
        JointMap.load(joint_map) if joint_map else JointMap.default())
    db = load_dbc(dbc) if dbc is not None else jm.load_dbc()
    counts: Counter[tuple[int, bool]] = Counter()
    first: dict[tuple[int, bool], float] = {}
    last: dict[tuple[int, bool], float] = {}
    dlcs: dict[tuple[int, bool], set[int]] = {}
    fd: set[tuple[int, bool]] = set()
    errors = remote = total = fd_frames = 0
    t_first = t_last = None
    log = CanLogFile(path)
    for msg in log.frames():
        total += 1
        t = float(msg.timestamp)
        t_first = t if t_first is None else min(t_first, t)
        t_last = t if t_last is None else max(t_last, t)
        if msg.is_error_frame:
            errors += 1
            continue
        if msg.is_remote_frame:
            remote += 1
        key = (int(msg.arbitration_id), bool(msg.is_extended_id))
        counts[key] += 1
        first.setdefault(key, t)
        last[key] = t
        dlcs.setdefault(key, set()).add(int(msg.dlc))
        if msg.is_fd:
            fd.add(key)
            fd_frames += 1
    uses, map_error = _uses(jm, db)
    ids = []
    unknown = unused = 0
    for key, c in sorted(counts.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        found = jm.message_at(db, *key)
        name = None
        if found is not None:
            name = found[0].name + ("" if found[1] is None else f" @node {found[1]}")
        used = uses.get(key, [])
        if found is None:
            unknown += c
        elif not used:
            unused += c
        ids.append({"id": show_id(*key), "extended": key[1], "fd": key in fd, "frames": c,
                    "rate_hz": _span(first[key], last[key], c)["rate_hz"], "dlc": sorted(dlcs[key]),
                    "message": name, "used_by": used})
    out: dict[str, Any] = {
        "format": "can", "frames_total": total, "error_frames": errors, "remote_frames": remote,
        "fd_frames": fd_frames, "unknown_frames": unknown,
        "unknown_ids": [i["id"] for i in ids if i["message"] is None], "unused_frames": unused,
        "skipped_records": log.skipped, "ids": ids, "joint_map": jm.source,
        "dbc": [str(dbc)] if dbc is not None else (
            [str(p) for p in ([jm.dbc_path] if jm.dbc_path else []) + list(jm.extra_dbc)] or None),
        "sampling": jm.sampling.describe(), "joint_map_error": map_error}
    if t_first is not None and t_last is not None:
        out.update(_span(t_first, t_last, total))
    return out


def format_can_info(info: dict[str, Any]) -> list[str]:
    """The text lines ``info`` prints for a CAN log's frames (after the time span)."""
    lines = [f"  frames: {info['frames_total']} ({info['error_frames']} error, {info['remote_frames']} remote, "
             f"{info['fd_frames']} CAN FD); unknown (ID not in the DBC): {info['unknown_frames']}"
             + (f" ({', '.join(info['unknown_ids'])})" if info["unknown_ids"] else "")
             + f"; in the DBC but unused by the joint map: {info['unused_frames']}"]
    dbc = ", ".join(info["dbc"]) if info["dbc"] else "(none)"
    lines.append(f"  DBC: {dbc} via joint map {info['joint_map']}; samples by {info['sampling']}")
    if info.get("joint_map_error"):
        lines.append(f"  joint map does not fit the DBC: {info['joint_map_error']}")
    rows = [["id", "kind", "frames", "rate", "dlc", "message", "used by the joint map"]]
    for f in info["ids"]:
        kind = ("ext" if f["extended"] else "std") + (" FD" if f["fd"] else "")
        rate = "-" if f["rate_hz"] is None else f"{f['rate_hz']:.1f} Hz"
        rows.append([f["id"], kind, str(f["frames"]), rate, ",".join(map(str, f["dlc"])),
                     f["message"] or "(unknown)", ", ".join(f["used_by"]) or "-"])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines.append("  " + "  ".join(h.ljust(w) for h, w in zip(rows[0], widths, strict=True)).rstrip())
    lines.append("  " + "  ".join("-" * w for w in widths))
    lines += ["  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows[1:]]
    return lines
