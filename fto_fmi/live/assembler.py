"""Cycle assembly: CAN frames (live or from a log) → one joint-state sample per cycle, through a joint map.

The same code serves the CAN-log reader and the live listener. Rules:

- A frame whose ID the joint map does not use is ignored and counted (``unknown_ids``); error frames,
  remote frames and frames whose length differs from the DBC's (``bad_dlc``) likewise.
- A cycle is **complete** when every message the map needs for position/velocity/effort has arrived, plus
  every truth message that is currently being received. Within a cycle frames may arrive in any order and
  with any delay (bursts, reordering).
- A cycle is **closed early** when a message already in it arrives again: if it lacks a required message it
  is dropped and counted (``dropped_cycles``, and per joint in ``missing``); a missing truth message only
  makes that cycle's ``tau_ext_ref`` None (``truth_missing``), and a truth message missing three cycles in
  a row is no longer waited for.
- Alignment: the protocol carries no cycle counter, so at the start, after a dropped cycle and after a gap
  the assembler is *unaligned* and also closes the open cycle at a silence longer than ``span_fraction``
  (default ½) of the cycle period (the median interval of the first mapped message's repeats); frames of
  a partial cycle closed that way are counted as ``orphan_frames``. Once a cycle starts after such a
  silence the assembler is aligned and splits cycles by content only. A cycle that has every required
  frame and waits only for truth is closed by such a silence too.
- Cycle time ``t`` is the earliest frame timestamp of the cycle rounded to 1 µs (the resolution of candump
  logs and SocketCAN), so a live run and its candump log give bit-identical cycles.
- Clock (optional): with ``period`` given (s, the arm's nominal cycle), cycle times follow a grid instead:
  ``t_k = t_{k-1} + period · (1 + cycles dropped in between)``, anchored at the first cycle's frame time
  and re-anchored forward (``clock_resyncs``) when the frame time runs more than ``resync`` s ahead of
  it (whole cycles lost), and after a reset; late frames (stalls, bursts) never move it backwards. Use it
  when the interface's timestamps jitter (USB adapters, network bridges): the observers then integrate
  over the arm's true sample interval instead of the transport's bursts.
- Continuity: a cycle is flagged ``reset`` (the observer must re-initialise) when it is the first, when
  time went backwards by more than ``backstep`` s (default 1 ms; less is taken as stamps of merged
  channels) or a cycle is not later than the one before (``time_jumps``), after a silence longer than
  ``gap`` s (``gaps``), or when the position jumps by more than ``jump`` rad beyond what the velocity
  explains (``restarts``: arm restarted).
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import can
import numpy as np

from ..errors import LogError
from ..logs.joint_map import JointMap, find_message

#: Consecutive cycles a truth message may be missing before the assembler stops waiting for it.
TRUTH_PATIENCE = 3
_KIND_INDEX = {"position": 0, "velocity": 1, "effort": 2, "truth": 3}


@dataclass(frozen=True)
class Cycle:
    """One assembled sample, SI units after the joint map: t (s), q (rad), q̇ (rad/s, None when the map
    has no velocity), τ (N·m), reference τ_ext (N·m, None without truth); ``reset`` tells the observer to
    re-initialise (``reason``: start, gap, time_jump, restart)."""

    t: float
    q: np.ndarray
    qd: np.ndarray | None
    tau: np.ndarray
    tau_ext_ref: np.ndarray | None
    index: int
    reset: bool = False
    reason: str | None = None


@dataclass
class AssemblerCounters:
    """What the assembler saw (counts since creation)."""

    frames: int = 0
    cycles: int = 0
    unknown_ids: int = 0
    bad_dlc: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    dropped_cycles: int = 0
    orphan_frames: int = 0
    truth_missing: int = 0
    gaps: int = 0
    time_jumps: int = 0
    restarts: int = 0
    clock_resyncs: int = 0
    missing: dict[str, int] = field(default_factory=dict)  #: joint → cycles dropped for lack of it

    def as_dict(self) -> dict[str, object]:
        """JSON-ready copy."""
        return asdict(self)


def _message(db: Any, message: str | int) -> Any:
    """The cantools message (the joint map was validated against ``db``, so it exists)."""
    msg = find_message(db, message)
    if msg is None:  # pragma: no cover - validate() raised already
        raise LogError(f"DBC has no message {message!r}")
    return msg


@dataclass(frozen=True)
class _Route:
    message: Any
    required: bool
    #: (kind index 0..3, joint index, signal name, gain, offset)
    fields: tuple[tuple[int, int, str, float, float], ...]


class CycleAssembler:
    """Feed CAN frames, get completed :class:`Cycle` objects (see the module docstring for the rules).

    ``gap``: silence (s) after which the next cycle re-initialises the observer; ``jump``: position
    discontinuity (rad) taken as an arm restart; ``span_fraction``: the silence, as a fraction of the
    period, that starts a new cycle while unaligned; ``period``/``resync``: the grid clock (s);
    ``backstep``: how far (s) a stamp may lie behind the newest without counting as a time jump.
    """

    def __init__(self, joint_map: JointMap, db: Any, *, gap: float = 0.1, jump: float = 0.1,
                 span_fraction: float = 0.5, period: float | None = None, resync: float = 0.02,
                 backstep: float = 1e-3) -> None:
        if period is not None and not (np.isfinite(period) and period > 0):
            raise LogError(f"cycle assembler: period must be > 0 s, got {period}")
        if not (np.isfinite(resync) and resync > 0):
            raise LogError(f"cycle assembler: resync must be > 0 s, got {resync}")
        self.grid_period = None if period is None else float(period)
        self.resync = float(resync)
        self.backstep = float(backstep)
        self._drops_since = 0
        joint_map.validate(db)
        self.joint_map = joint_map
        self._has_velocity = joint_map.has_velocity
        self._has_truth = joint_map.has_truth
        self.db = db
        self.n = joint_map.n_joints
        self.gap = float(gap)
        self.jump = float(jump)
        self.span_fraction = float(span_fraction)
        self.counters = AssemblerCounters(missing={name: 0 for name in joint_map.joint_names})
        self._routes: dict[tuple[int, bool], _Route] = {}
        fields: dict[int, list[tuple[int, int, str, float, float]]] = {}
        messages: dict[int, Any] = {}
        required: set[int] = set()
        for j, joint in enumerate(joint_map.joints):
            for fname, ref in joint.signals():
                msg = _message(db, ref.message)
                messages[msg.frame_id] = msg
                fields.setdefault(msg.frame_id, []).append(
                    (_KIND_INDEX[fname], j, ref.signal, ref.gain, ref.offset))
                if fname != "truth":
                    required.add(msg.frame_id)
        for fid, msg in messages.items():
            self._routes[(fid, bool(msg.is_extended_frame))] = _Route(msg, fid in required, tuple(fields[fid]))
        if not required:
            raise LogError(f"{joint_map.source}: the joint map uses no position/effort message")
        self._required = frozenset(required)
        self._joints_of = {fid: {f[1] for f in fields[fid] if f[0] != 3} for fid in required}
        self._ref_id = _message(db, joint_map.joints[0].position.message).frame_id
        self._truth_active: set[int] = set()
        self._truth_misses: dict[int, int] = {}
        self._open: dict[int, tuple[_Route, dict[str, float]]] = {}
        self._open_t: float = 0.0
        self._last_ref_ts: float | None = None
        self._intervals: deque[float] = deque(maxlen=9)
        self.period: float | None = None   #: estimated cycle period, s
        self._last_ts: float | None = None
        self._first_ts: float | None = None
        self._aligned = False
        self._prev: Cycle | None = None
        self._pending_reason: str | None = "start"
        #: timestamp (s) of the last frame that carried data of each joint
        self.last_seen: list[float | None] = [None] * self.n

    # ------------------------------------------------------------------ public
    def feed(self, msg: can.Message) -> list[Cycle]:
        """Take one frame; return the cycles it completed (usually none or one)."""
        c = self.counters
        c.frames += 1
        if msg.is_error_frame:
            c.error_frames += 1
            return []
        if msg.is_remote_frame:
            c.remote_frames += 1
            return []
        route = self._routes.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if route is None:
            c.unknown_ids += 1
            return []
        if len(msg.data) != route.message.length:
            c.bad_dlc += 1
            return []
        ts = float(msg.timestamp)
        fid = msg.arbitration_id
        out: list[Cycle] = []
        prev_ts = self._last_ts
        if prev_ts is None:
            self._first_ts = ts
            self._last_ts = ts
        elif ts < prev_ts - self.backstep:
            out += self._close()
            self._pending_reason = "time_jump"
            self._unalign()
            self._last_ts = ts
        elif ts - prev_ts > self.gap:
            out += self._close()
            self._pending_reason = "gap"
            self._unalign()
            self._last_ts = ts
        elif ts > prev_ts:
            self._last_ts = ts  # a stamp slightly behind the newest (merged channels) is not a jump
        if fid == self._ref_id:
            self._note_period(ts)
        if self._open:
            if fid in self._open:
                out += self._close()
            elif self.period is not None and prev_ts is not None \
                    and ts - prev_ts > self.span_fraction * self.period:
                if self._required.issubset(self._open):
                    out += self._close()  # only optional (truth) frames were missing: the next cycle began
                elif not self._aligned:
                    out += self._close(realign=True)
        if not self._open and not self._aligned and self.period is not None and prev_ts is not None \
                and ts - prev_ts > self.span_fraction * self.period:
            self._aligned = True
        values = route.message.decode(bytes(msg.data), decode_choices=False, scaling=True)
        if not self._open:
            self._open_t = ts
        self._open[fid] = (route, values)
        if route.required:
            for j in self._joints_of[fid]:
                self.last_seen[j] = ts
        else:
            self._truth_active.add(fid)
        if self._required.issubset(self._open) and self._truth_active.issubset(self._open):
            out += self._close()
        return out

    def _unalign(self) -> None:
        self._aligned = False
        self._last_ref_ts = None

    def flush(self) -> list[Cycle]:
        """Close the open cycle (end of log or bus): complete → returned, incomplete → dropped and counted."""
        return self._close()

    def stale_joints(self, timeout: float) -> list[int]:
        """Indices of joints with no frame for more than ``timeout`` s before the newest frame seen."""
        if self._last_ts is None:
            return []
        now = self._last_ts
        first = self._first_ts if self._first_ts is not None else now
        return [j for j, seen in enumerate(self.last_seen)
                if (first if seen is None else seen) < now - timeout]

    # ---------------------------------------------------------------- internal
    def _note_period(self, ts: float) -> None:
        last = self._last_ref_ts
        self._last_ref_ts = ts
        if last is not None and ts > last:
            self._intervals.append(ts - last)
            ordered = sorted(self._intervals)
            self.period = ordered[len(ordered) // 2]  # median (upper for an even count)

    def _close(self, realign: bool = False) -> list[Cycle]:
        if not self._open:
            return []
        got = self._open
        t_first = self._open_t
        self._open = {}
        c = self.counters
        if not self._required.intersection(got):
            c.orphan_frames += len(got)
            return []
        missing = self._required.difference(got)
        if missing and realign:
            c.orphan_frames += len(got)
            return []
        if missing:
            c.dropped_cycles += 1
            self._drops_since += 1
            self._aligned = False
            for fid in missing:
                for j in self._joints_of[fid]:
                    c.missing[self.joint_map.joints[j].name] += 1
            return []
        for fid in list(self._truth_active):
            if fid in got:
                self._truth_misses[fid] = 0
            else:
                c.truth_missing += 1
                self._truth_misses[fid] = self._truth_misses.get(fid, 0) + 1
                if self._truth_misses[fid] >= TRUTH_PATIENCE:
                    self._truth_active.discard(fid)
        return [self._build(got, t_first)]

    def _build(self, got: dict[int, tuple[_Route, dict[str, float]]], t_first: float) -> Cycle:
        n = self.n
        arr = np.full((4, n), np.nan)
        for route, values in got.values():
            for kind, j, sig, gain, offset in route.fields:
                arr[kind, j] = gain * float(values[sig]) + offset
        t = float(f"{t_first:.6f}")
        grid = self.grid_period
        if grid is not None and self._prev is not None and self._pending_reason is None:
            t_grid = float(f"{self._prev.t + grid * (1 + self._drops_since):.6f}")
            if t - t_grid > self.resync:  # frames ran ahead (whole cycles lost?): jump forward
                self.counters.clock_resyncs += 1
            else:  # late frames (stalls, bursts) stay on the grid: the grid never runs backwards
                t = t_grid
        self._drops_since = 0
        q, tau = arr[0], arr[2]
        qd = arr[1] if self._has_velocity else None
        ref = arr[3] if self._has_truth and not np.isnan(arr[3]).any() else None
        reason = self._pending_reason
        prev = self._prev
        if reason is None and prev is not None:
            dt = t - prev.t
            if dt <= 0:
                reason = "time_jump"
            else:
                predicted = prev.q if prev.qd is None else prev.q + prev.qd * dt
                if np.abs(q - predicted).max() > self.jump:
                    reason = "restart"
        if reason == "time_jump":
            self.counters.time_jumps += 1
        elif reason == "gap":
            self.counters.gaps += 1
        elif reason == "restart":
            self.counters.restarts += 1
        self._pending_reason = None
        cycle = Cycle(t=t, q=q, qd=qd, tau=tau, tau_ext_ref=ref, index=self.counters.cycles,
                      reset=reason is not None, reason=reason)
        self.counters.cycles += 1
        self._prev = cycle
        return cycle
