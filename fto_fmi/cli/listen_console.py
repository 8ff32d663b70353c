"""What ``fto-fmi listen`` shows: the status line, the exit summary with its events in time order, the
warnings, and the hint when the bus stays silent.

Every function turns the listener's ``status()`` / ``summary()`` dicts (:mod:`fto_fmi.live.listener`) into
text; the CLI prints it. A figure that was not measured (no cycle estimated yet) shows as ``-``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from ._common import format_table

#: Exit code of a run that estimated nothing: no frame heard, or no frame that completed a cycle.
NO_TRAFFIC_EXIT = 3
#: Seconds without any frame before the console says where it listens and what to check.
SILENCE_HINT_S = 3.0
#: Timeline rows printed at most (all of them are in ``--json`` / ``--summary``).
MAX_LISTED = 60

#: Why the observers were re-initialised (the sample former's and the listener's reasons).
RESET_REASONS = {"gap": "gap in the frames", "time_jump": "time jumped", "restart": "arm restarted",
                 "diverged": "observer diverged"}


def _num(value: Any, fmt: str, unit: str = "") -> str:
    """``value`` formatted, or ``-`` when it was not measured (None, NaN)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:{fmt}}{unit}"


def alarm_count(alarms: Mapping[str, int] | None) -> str:
    """``"3 (1 collision)"``: detection events raised, the collisions among them."""
    alarms = alarms or {}
    total = sum(int(v) for v in alarms.values())
    return f"{total} ({int(alarms.get('collision', 0))} collision)"


def status_line(st: Mapping[str, Any]) -> str:
    """One status line: elapsed, cycles/s, cycles, drops, latency p99, lag behind the bus, τ̂, alarms."""
    tau = st.get("tau_ext")
    tau_s = "-" if tau is None else " ".join(f"{v:+7.3f}" for v in tau)
    stale = f" stale {','.join(st['stale'])}" if st.get("stale") else ""
    lagging = " LAGGING (alarms unreliable)" if st.get("lagging") else ""
    return (f"{st['elapsed']:7.1f} s  {st['rate_hz']:6.0f} cyc/s  frames {st.get('frames', '-')}  cycles {st['cycles']}"
            f"  dropped {st['dropped']}  unknown {st['unknown']}  p99 {_num(st.get('p99_ms'), '.3f', ' ms')}"
            f"  lag {_num(st.get('lag_ms'), '.1f', ' ms')}  tau_ext [{tau_s}] N·m  alarm {st['alarm']}"
            f"  alarms {alarm_count(st.get('alarms'))}{stale}{lagging}")


def _note_text(row: Mapping[str, Any]) -> tuple[str, str]:
    """A listener note in words: (what, details)."""
    kind = str(row.get("kind"))
    if kind == "observer_reset":
        reason = str(row.get("reason"))
        return "observer reset", RESET_REASONS.get(reason, reason)
    if kind == "lag":
        if row.get("phase") == "over":
            return "lagging", (f"{_num(row.get('lag_ms'), '.1f')} ms behind the bus > limit "
                               f"{_num(row.get('limit_ms'), '')} ms: alarms from here on unreliable")
        return "lag back", f"{_num(row.get('lag_ms'), '.1f')} ms behind the bus"
    if kind == "joint_timeout":
        return "joint timeout", f"silent: {', '.join(row.get('joints') or [])}"
    if kind == "joints_reporting":
        joints = row.get("joints") or []
        return "joints reporting", "every joint again" if not joints else f"still silent: {', '.join(joints)}"
    if kind == "implausible":
        return "implausible", str(row.get("message"))
    if kind == "bus_error_frame":
        return "error frame", f"first of class {row.get('class')} (data {row.get('data') or '-'})"
    rest = ", ".join(f"{k} {v}" for k, v in row.items() if k not in ("t", "kind") and v is not None)
    return kind.replace("_", " "), rest


def timeline_rows(timeline: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """Table rows (header first): onset, end, duration, joint, event, peak, peak time, note."""
    rows = [["onset [s]", "end [s]", "duration [s]", "joint", "event", "peak [N·m]", "peak at [s]", "note"]]
    for r in timeline:
        if r.get("kind") != "detection":
            what, details = _note_text(r)
            rows.append([f"{float(r['t']):.3f}", "", "", "", what, "", "", details])
            continue
        notes = []
        if r.get("open"):
            notes.append("still on at exit: end unknown, peak so far")
        if not r.get("reliable", True):
            notes.append("raised while lagging: unreliable")
        rows.append([f"{float(r['onset']):.3f}", "open" if r.get("open") else f"{float(r['end']):.3f}",
                     "-" if r.get("open") else f"{float(r['duration']):.3f}", str(r["joint_name"]),
                     str(r["level"]), f"{float(r['peak']):+.3f}", f"{float(r['peak_time']):.3f}",
                     "; ".join(notes)])
    return rows


def timeline_lines(timeline: Sequence[Mapping[str, Any]], limit: int = MAX_LISTED) -> list[str]:
    """The events in time order as a table (at most ``limit`` rows, the rest counted)."""
    if not timeline:
        return ["listen: no events"]
    detections = [r for r in timeline if r.get("kind") == "detection"]
    resets = sum(1 for r in timeline if r.get("kind") == "observer_reset")
    head = (f"listen: {len(detections)} detection events, {resets} observer resets, "
            f"{len(timeline) - len(detections) - resets} other notes, in time order (s since the first cycle; "
            "peak: the signed tau_ext of largest |tau_ext| over the event)")
    shown = list(timeline[:limit])
    lines = [head, *format_table(timeline_rows(shown))]
    if len(timeline) > limit:
        lines.append(f"  … {len(timeline) - limit} more rows not shown (all are in --json and --summary)")
    return lines


def summary_text(s: Mapping[str, Any], where: str = "the bus") -> str:
    """The exit summary: counts, latency and lag (when any cycle was estimated), events in time order, and
    last the warnings (:func:`warning_lines`)."""
    a, li = s["assembler"], s["listener"]
    lines = [
        f"listen: {a['frames']} frames, {a['cycles']} cycles, {a['dropped_cycles']} dropped, "
        f"{a['unknown_ids']} unknown, {a['bad_dlc']} bad DLC, {a['error_frames']} error frames, "
        f"{li['bus_errors']} bus errors, {li['reconnects']} reconnects, {li['resets']} observer resets",
    ]
    lat, lag = s.get("latency") or {}, s.get("lag") or {}
    if lat.get("count"):
        lines.append(f"listen: latency frame->estimate p50 {_num(lat.get('p50_ms'), '.3f')} ms, p99 "
                     f"{_num(lat.get('p99_ms'), '.3f')} ms, max {_num(lat.get('max_ms'), '.3f')} ms")
    if lag.get("count"):
        lines.append(f"listen: lag behind the bus p50 {_num(lag.get('p50_ms'), '.3f')} ms, p99 "
                     f"{_num(lag.get('p99_ms'), '.3f')} ms, max {_num(lag.get('max_ms'), '.3f')} ms "
                     f"(limit {_num(lag.get('limit_ms'), '')} ms)")
    classes = s.get("error_classes") or {}
    if classes:
        lines.append("listen: error frames by class: " + ", ".join(f"{k} {v}" for k, v in sorted(classes.items())))
    record = s.get("record")
    if record:
        lines.append(f"listen: recorded {record['cycles']} cycles to {record['path']}"
                     + (f" ({record['dropped']} dropped)" if record.get("dropped") else ""))
    frame_log = s.get("frame_log")
    if frame_log:
        lines.append(f"listen: wrote {frame_log['frames']} frames to {frame_log['path']}" if not frame_log.get("error")
                     else f"listen: {frame_log['path']} not written: {frame_log['error']}")
    if a["cycles"]:
        lines.append(f"listen: alarms {alarm_count(s.get('alarms'))}")
        lines += timeline_lines(s.get("timeline") or [])
        if s.get("events_omitted"):
            lines.append(f"listen: {s['events_omitted']} later notes not kept (only counted)")
    return "\n".join(lines + warning_lines(s, where))


def warning_lines(s: Mapping[str, Any], where: str = "the bus") -> list[str]:
    """Warnings of the run, each one line (the end of the summary; on stderr with ``--quiet``/``--json``)."""
    a, li = s["assembler"], s["listener"]
    out = []
    if not a["frames"]:
        out.append(f"listen: WARNING: no frame heard on {where} in {float(s['duration_s']):.1f} s; nothing "
                   f"estimated (exit {NO_TRAFFIC_EXIT})")
    elif not a["cycles"]:
        out.append(f"listen: WARNING: {a['frames']} frames heard on {where} but none completed a cycle "
                   f"({a['unknown_ids']} unknown IDs, {a['bad_dlc']} bad DLC, {a['dropped_cycles']} dropped "
                   f"cycles); check --joint-map and --dbc against what the arm sends (exit {NO_TRAFFIC_EXIT})")
    lag = s.get("lag") or {}
    if lag.get("episodes"):
        out.append(f"listen: WARNING: lagged more than {_num(lag.get('limit_ms'), '')} ms behind the bus "
                   f"{lag['episodes']} time(s), {lag['lagging_samples']} samples; {li['unreliable_alarms']} "
                   "alarm(s) raised then are unreliable (late)")
    if li.get("rx_overflows"):
        out.append(f"listen: WARNING: {li['rx_overflows']} frames dropped by the kernel (receive buffer full)")
    if li.get("processing_errors"):
        out.append(f"listen: WARNING: {li['processing_errors']} frames could not be processed (last: "
                   f"{s.get('last_error')})")
    return out


def exit_code(s: Mapping[str, Any]) -> int:
    """0, or :data:`NO_TRAFFIC_EXIT` when no cycle was estimated."""
    return 0 if s["assembler"]["cycles"] else NO_TRAFFIC_EXIT


def bus_description(interface: str | None, channel: str | None, channel_info: str) -> str:
    """``"-i remote -c ws://127.0.0.1:5/ (python-can: …)"``: what was opened, in the options' words."""
    return f"-i {interface or '?'} -c {channel or '?'} ({channel_info})"


def silence_hint(interface: str | None, where: str, seconds: float, heard_before: bool) -> str:
    """The hint after ``seconds`` without a frame: where the console listens and what to check."""
    if heard_before:
        return (f"listen: no frame for {seconds:.0f} s on {where} after frames came; the arm stopped sending or "
                "the bus went away (the listener keeps listening)")
    check = {
        "remote": "-c is the bridge's URL (ws://127.0.0.1:PORT/, as the bridge printed it), the bridge is "
                  "running, and the arm sends to the same URL",
        "socketcan": "-c names the interface the arm sends on ('ip -details link show' lists them, state UP), "
                     "and its bit rate matches the arm's",
        "virtual": "-c is the channel name the sender uses, in the same process (python-can's virtual bus "
                   "connects nothing across processes)",
    }.get(interface or "", "-c/--channel and -b/--bitrate match the bus the arm is on")
    return (f"listen: no frame heard for {seconds:.0f} s on {where}; check that the arm is started "
            f"(e.g. fto-fmi sim-arm on the same bus), that {check}")


class SilenceWatch:
    """Watches the frame count in the status snapshots; says once per silence when ``after`` s passed with
    no new frame (s, the snapshots' ``elapsed`` clock)."""

    def __init__(self, after: float = SILENCE_HINT_S) -> None:
        self.after = after
        self._frames = 0
        self._since = 0.0
        self._told = False

    def check(self, elapsed: float, frames: int) -> bool | None:
        """None, or — the first time a silence reaches ``after`` s — whether frames came before it."""
        if frames != self._frames:
            self._frames, self._since, self._told = frames, elapsed, False
            return None
        if not self._told and elapsed - self._since >= self.after:
            self._told = True
            return frames > 0
        return None
