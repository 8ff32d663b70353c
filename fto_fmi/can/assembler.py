"""Sample formation: CAN frames (live or from a log) → one joint-state sample per tick, through a joint map.

The same code serves the CAN-log reader (``analyze``, ``info``) and the live listener (``listen``): both feed
it frames in arrival order and get the same samples, bit for bit. Each joint-map signal is a timestamped
stream of one **source** (frame ID, standard/extended, multiplexer value). A sample is formed only from
frames proven to belong to one **tick** of the sender; the joint map's ``[sampling]`` says how:

- ``mode = "counter"``: every used message carries a sequence signal (``counter``); frames with the same
  (unwrapped) counter value form a tick.
- ``mode = "trigger"``: a trigger message the map names. ``edge = "closes"`` (default): the trigger is the
  tick's last frame; at its arrival the tick takes every source's latest frame since the previous trigger
  (earlier ones since then are ``superseded_frames``: their own trigger was lost). ``edge = "opens"`` (a
  CANopen SYNC): frames after trigger k, up to the next trigger and at most one trigger period later,
  belong to tick k (later ones are ``unassigned_frames``).
- ``mode = "time"`` (default): time proximity on a grid. The reference stream (joint 1's position) fixes
  tick times ``T(k) = φ + k·P`` (:mod:`fto_fmi.can.grid`: period and phase fitted to its frames); every
  source has its own offset from the grid (learned, taken within ±½ period of the reference); a frame goes
  to the tick nearest its time minus its source's offset if it lies within ``tolerance`` (default 0.45) of
  the period from it, else it is an ``ambiguous_frame``; three reference frames in a row off the grid (the
  sender's clock jumped) make it acquire the grid anew (``regrids``). Jitter below the tolerance never moves a frame to
  another tick, and a lost frame leaves a hole instead of shifting later frames.

Every mode: a tick is emitted as soon as every source **due** in it has a frame there (a source due every
tick, or every m-th tick when it is m times slower, as measured); a tick is decided without a missing due
frame once a later frame of that source proves it lost, once it lies :data:`HORIZON` ticks behind the
newest (a source went silent), or at the end of input. A source without a frame
in the tick is **held** from its latest earlier frame when that frame is no older than ``max_age`` (the
map's, else: never in modes counter/trigger; in mode time, 1.5 periods of the source's own rate for a
source slower than the reference, never for one at the reference rate): counted (``held_values``, the
oldest age in ``held_max_age_s``). Otherwise the tick is **dropped** and counted (``dropped_cycles``, per
joint in ``missing``) — never completed from another tick. A second frame of one source in a tick, a frame
of a tick already decided (``late_frames``), a frame no tick claims: dropped and counted, and a tick with
two frames of one source is dropped whole. Truth (optional) sources are waited for like the others; a tick
whose truth is lost keeps the sample without a reference (``truth_missing``); a truth source missing
:data:`TRUTH_PATIENCE` ticks in a row is no longer waited for until it returns.

What each side looks at: live, a tick is decided from the frames received so far (the past only); offline
the log's frames are fed in the same order to the same code, so it decides on the same information —
hence identical samples. The one look-ahead is the acquisition of mode time: after the start and after a
reset the first :data:`~fto_fmi.can.grid.ACQUIRE` reference periods are held back and replayed once the
grid is fixed (live: the first sample comes ~8 periods late), the same on both sides.

Other frames: IDs not in the DBC (``unknown_ids``), DBC messages or multiplexer values the map does not use
(``unused_frames``), a length other than the DBC's (``bad_dlc``), undecodable data (``decode_errors``),
error and remote frames: ignored and counted.

Sample time ``t`` is the earliest frame of the tick (the trigger included), rounded to 1 µs (the resolution
of candump logs and SocketCAN). Clock (optional): with ``period`` given (s, the arm's nominal cycle), sample
times follow a grid instead: ``t_k = t_{k-1} + period · (1 + ticks dropped in between)``, re-anchored forward
(``clock_resyncs``) when the frame time stays more than ``resync`` s ahead for :data:`RESYNC_AFTER` samples at
the sender's pace (ticks lost without trace; a stalled sender's backlog, which comes in a burst, is not
that), and after a reset. Without it, a sample whose interval lies more than half a period off the measured
period (ticks lost counted in) is flagged ``irregular`` and counted (``irregular_intervals``): frames
stamped on arrival that came late or in a burst, so the sample times — and the estimates on them — are off.
Continuity: a sample is flagged ``reset`` (the observer must re-initialise) when it is the first, when time went
backwards by more than ``backstep`` s (``time_jumps``), after a silence longer than ``gap`` s (``gaps``) — both also
restart sample formation — or when the position jumps by more than ``jump`` rad beyond what the velocity
explains (``restarts``: arm restarted).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import LogError
from .fastdecode import Extractor, compile_message
from .grid import ACQUIRE, TickGrid
from .joint_map import JointMap, Source

#: Consecutive ticks a truth source may be missing before the assembler stops waiting for it.
TRUTH_PATIENCE = 3
_KIND_INDEX = {"position": 0, "velocity": 1, "effort": 2, "truth": 3}
#: Held-back frames of mode time before the grid is forced (bounds memory without a reference stream).
_BUFFER_LIMIT = 4096
#: Ticks an incomplete tick may wait behind the newest before it is decided (bounds memory and delay when
#: a source goes silent).
HORIZON = 32
#: Reference frames in a row off the grid (mode time) after which the grid is acquired anew.
_OFF_GRID_LIMIT = 3
#: Grid clock: samples in a row with the frames more than ``resync`` ahead of the grid and at the sender's
#: pace (no burst), before the grid is re-anchored forward.
RESYNC_AFTER = 8
_new = object.__new__


@dataclass(frozen=True)
class Cycle:
    """One assembled sample, SI units after the joint map: t (s), q (rad), q̇ (rad/s, None when the map
    has no velocity), τ (N·m), reference τ_ext (N·m, None without truth); ``reset`` tells the observer to
    re-initialise (``reason``: start, gap, time_jump, restart); ``held``: values taken from an earlier frame."""

    t: float
    q: np.ndarray
    qd: np.ndarray | None
    tau: np.ndarray
    tau_ext_ref: np.ndarray | None
    index: int
    reset: bool = False
    reason: str | None = None
    held: int = 0
    #: q, q̇, τ as the rows of one [3, n] array (q, qd, tau above are its rows; qd NaN without velocity)
    state: np.ndarray | None = field(default=None, compare=False, repr=False)
    #: frame clock: the interval to the previous sample is off the measured period (``irregular_intervals``)
    irregular: bool = False


@dataclass
class AssemblerCounters:
    """What the assembler saw (counts since creation)."""

    frames: int = 0
    cycles: int = 0
    unknown_ids: int = 0        #: frames whose ID (standard/extended) is not in the DBC
    unused_frames: int = 0      #: frames of DBC messages (or multiplexer values) the joint map does not use
    bad_dlc: int = 0
    decode_errors: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    dropped_cycles: int = 0
    ambiguous_frames: int = 0
    late_frames: int = 0
    unassigned_frames: int = 0
    superseded_frames: int = 0
    held_values: int = 0
    held_max_age_s: float = 0.0
    truth_missing: int = 0
    gaps: int = 0
    time_jumps: int = 0
    restarts: int = 0
    clock_resyncs: int = 0
    #: frame clock: samples whose interval to the previous one is more than half a period off the measured
    #: period (times its ticks, lost ones counted) — frames stamped on arrival that came late or in a burst
    #: (a stalled sender catching up, a batching adapter): their times are not when they were measured, and
    #: estimates on them are off (use the grid clock, ``period``)
    irregular_intervals: int = 0
    regrids: int = 0            #: mode time: grid acquired anew after the sender's clock jumped
    missing: dict[str, int] = field(default_factory=dict)  #: joint → ticks dropped for lack of it

    def as_dict(self) -> dict[str, object]:
        """JSON-ready copy."""
        return asdict(self)


class _Stream:
    """One source's state: the fields it carries and what was seen of it."""

    def __init__(self, source: Source, required: bool) -> None:
        self.source = source
        self.key = source.key
        self.required = required
        self.fields: list[tuple[int, int, str, float, float]] = []
        self.history: deque[tuple[int, float, dict[str, float]]] = deque(maxlen=12)
        self.pending: list[tuple[float, dict[str, float]]] = []   # mode trigger/closes
        self.offset: float | None = None     # mode time: s from the grid
        self.steps: deque[int] = deque(maxlen=5)
        self.last_tick: int | None = None
        self.active = True                   # truth: waited for
        self.misses = 0
        self.superseded = 0                  # mode trigger/closes: frames replaced since the last trigger
        self.joints: list[int] = []          # the joints whose position/velocity/effort it carries

    @property
    def stride(self) -> int:
        """Ticks between this source's frames (1 until measured)."""
        return min(self.steps) if self.steps else 1

    def clear(self) -> None:
        self.superseded = 0
        self.history.clear()
        self.pending.clear()
        self.offset = None
        self.steps.clear()
        self.last_tick = None


class _Tick:
    __slots__ = ("ambiguous", "frames", "k", "t_first")

    def __init__(self, k: int) -> None:
        self.k = k
        self.frames: dict[tuple[int, bool, int | None], tuple[float, dict[str, float]]] = {}
        self.t_first = np.inf
        self.ambiguous = False


def _fresh_until(floor: float, timeout: float) -> float:
    """The latest newest-frame time ``now`` (s) at which ``floor >= now - timeout`` still holds, as floats
    round (``now - timeout`` never decreases as ``now`` grows, so it then holds for every earlier ``now``):
    ``floor + timeout``, stepped down an ulp at a time while its rounding went past that."""
    until = floor + timeout
    while until - timeout > floor:
        until = math.nextafter(until, -math.inf)
    return until


def _row_filler(order: list[_Stream], flat: dict[tuple[int, bool, int | None],
                list[tuple[int, str, float, float]]], n: int) -> Any:
    """A generated function ``fill(values_1, …, values_S)`` (each source's decoded frame, in ``order``) →
    the flat rows q, q̇, τ, truth of every joint (floats, NaN where no source carries one): for each field
    ``gain · float(value) + offset``, the very expression of :meth:`CycleAssembler._build`, without its
    per-field loop. A finite int or float gain or offset is written as a constant (``repr`` round-trips it
    exactly), any other number is bound by name."""
    items: list[str] = ["_nan"] * (4 * n)
    space: dict[str, Any] = {"_nan": math.nan}

    def constant(value: Any, name: str) -> str:
        if type(value) in (int, float) and math.isfinite(value):
            return f"({value!r})"
        space[name] = value
        return name

    for a, s in enumerate(order):
        for b, (i, sig, gain, offset) in enumerate(flat[s.key]):
            items[i] = f"{constant(gain, f'_g{a}_{b}')} * float(v{a}[{sig!r}]) + {constant(offset, f'_o{a}_{b}')}"
    args = ", ".join(f"v{a}" for a in range(len(order)))
    src = f"def fill({args}):\n    return [{', '.join(items)}]\n"
    exec(compile(src, "<cycle assembler rows>", "exec"), space)  # noqa: S102 - names and repr'd signal names
    return space["fill"]


class CycleAssembler:
    """Feed CAN frames, get completed :class:`Cycle` objects (see the module docstring for the rules).

    ``gap``: silence (s) after which the next sample re-initialises the observer; ``jump``: position
    discontinuity (rad) taken as an arm restart; ``period``/``resync``: the grid clock (s); ``backstep``: how
    far (s) a stamp may lie behind the newest without counting as a time jump. ``decode``: ``"compiled"``
    (default: the joint map's signals through :mod:`fto_fmi.can.fastdecode`) or ``"cantools"`` (every
    frame through cantools, the oracle; same samples, slower). ``fast``: the specialised paths of mode
    trigger, edge "closes" (a compiled frame taken inline, a tick every source sent formed in one pass and its
    rows filled by one generated function); False: the generic code (same samples and counters, slower).
    """

    def __init__(self, joint_map: JointMap, db: Any, *, gap: float = 0.1, jump: float = 0.1,
                 period: float | None = None, resync: float = 0.02, backstep: float = 1e-3,
                 decode: str = "compiled", fast: bool = True) -> None:
        if decode not in ("compiled", "cantools"):
            raise LogError(f"cycle assembler: decode must be 'compiled' or 'cantools', got {decode!r}")
        for name, value in (("gap", gap), ("jump", jump), ("resync", resync), ("backstep", backstep)):
            if not (np.isfinite(value) and value > 0):
                raise LogError(f"cycle assembler: {name} must be > 0, got {value}")
        if period is not None and not (np.isfinite(period) and period > 0):
            raise LogError(f"cycle assembler: period must be > 0 s, got {period}")
        self.fast = bool(fast)  #: the specialised paths are used (see the class docstring)
        self.grid_period = None if period is None else float(period)
        self.resync = float(resync)
        self.backstep = float(backstep)
        self.gap = float(gap)
        self.jump = float(jump)
        resolved = joint_map.resolve(db)
        self.joint_map = joint_map
        self.db = db
        self.sampling = joint_map.sampling
        self.n = joint_map.n_joints
        self._has_velocity = joint_map.has_velocity
        self._has_truth = joint_map.has_truth
        self.counters = AssemblerCounters(missing={name: 0 for name in joint_map.joint_names})
        streams: dict[tuple[int, bool, int | None], _Stream] = {}
        for r in resolved:
            st = streams.get(r.source.key)
            if st is None:
                st = streams[r.source.key] = _Stream(r.source, required=False)
            st.required |= r.field != "truth"
            st.fields.append((_KIND_INDEX[r.field], r.joint, r.ref.signal, r.ref.gain, r.ref.offset))
        self._streams = streams
        self._order = list(streams.values())
        if not any(s.required for s in self._order):
            raise LogError(f"{joint_map.source}: the joint map uses no position/effort message")
        self._joints_of = {k: sorted({f[1] for f in s.fields if f[0] != 3}) for k, s in streams.items()}
        for k, st in streams.items():
            st.joints = self._joints_of[k]
        #: (ID, extended?) → (the DBC message, its multiplexer signal or None)
        self._ids: dict[tuple[int, bool], tuple[Any, str | None]] = {}
        wanted: dict[tuple[int, bool], list[str]] = {}
        for s in self._order:
            mux_name = next((sig.name for sig in s.source.message.signals if sig.is_multiplexer), None)
            self._ids[(s.source.frame_id, s.source.extended)] = (s.source.message, mux_name)
            names = wanted.setdefault((s.source.frame_id, s.source.extended), [])
            names += [f[2] for f in s.fields]
            if self.sampling.mode == "counter":
                names.append(str(self.sampling.counter))
        #: (ID, extended?) → the precompiled decode of just the signals read from it (None: cantools decodes)
        self.decoders: dict[tuple[int, bool], Extractor | None] = {
            key: compile_message(self._ids[key][0], names) if decode == "compiled" else None
            for key, names in wanted.items()}
        self._ref = streams[resolved[0].source.key]   # joint 1's position
        self._trigger_key: tuple[int, bool] | None = None
        self._in_dbc: dict[tuple[int, bool], bool] = {}
        self._trigger_joints: list[int] = []
        self._opens = self.sampling.mode == "trigger" and self.sampling.edge == "opens"
        self._closes = self.sampling.mode == "trigger" and self.sampling.edge == "closes"
        self._mode = self.sampling.mode
        #: per stream: (flat index kind·n + joint, signal, gain, offset) of each field it carries
        self._flat = {k: [(kind * self.n + j, sig, gain, off) for kind, j, sig, gain, off in st.fields]
                      for k, st in streams.items()}
        if self.sampling.mode == "trigger":
            assert self.sampling.trigger is not None
            trig = joint_map.place(db, self.sampling.trigger, "[sampling] trigger")
            self._trigger_key = (trig.frame_id, trig.extended)
            self._trigger_joints = sorted({j for s in self._order if s.key[:2] == self._trigger_key
                                           for j in self._joints_of[s.key]})
        #: the fast path of feed: (ID, extended?) → (extractor, payload length, stream, the joints whose last
        #: frame time it sets (empty for a truth source)) for every message that is compiled, not multiplexed
        #: and not the trigger
        self._route: dict[tuple[int, bool], tuple[Extractor, int, _Stream, tuple[int, ...]]] = {}
        for key, extract in self.decoders.items():
            message, mux_name = self._ids[key]
            stream = streams.get((key[0], key[1], None))
            if extract is not None and mux_name is None and key != self._trigger_key and stream is not None:
                self._route[key] = (extract, int(message.length), stream,
                                    tuple(stream.joints) if stream.required else ())
        #: the fast path of the trigger of edge "closes" (compiled, not multiplexed): (extractor, length, stream)
        self._trigger_route: tuple[Extractor, int, _Stream] | None = None
        if self._trigger_key is not None and not self._opens:
            trigger_extract = self.decoders.get(self._trigger_key)
            known = self._ids.get(self._trigger_key)
            stream = streams.get((self._trigger_key[0], self._trigger_key[1], None))
            if trigger_extract is not None and known is not None and known[1] is None and stream is not None:
                self._trigger_route = (trigger_extract, int(known[0].length), stream)
        #: mode trigger/closes with ``fast``: feed takes a routed frame inline and a tick every source sent is
        #: formed in one pass (:meth:`_close_fast`)
        self._closes_fast = self.fast and self._closes
        self._fill = _row_filler(self._order, self._flat, self.n)
        self._counter_bits = 0
        if self.sampling.mode == "counter":
            sig = next(g for g in self._ref.source.message.signals if g.name == self.sampling.counter)
            self._counter_bits = int(sig.length)
        #: timestamp (s) of the last frame that carried data of each joint
        self.last_seen: list[float | None] = [None] * self.n
        self._seen_floor: float | None = None   # a lower bound of min(last_seen) (None: to be computed)
        self._floor_first: float | None = None
        #: no joint can be stale (for the timeout of the latest :meth:`stale_joints` call) while the newest frame
        #: time stays at or below this (s; −inf: ask stale_joints): a caller may skip the call until then
        self.fresh_until = -math.inf
        self.period: float | None = None   #: measured tick period, s
        self._prev: Cycle | None = None
        self._prev_flat: list[float] = []   # the previous sample's flat rows (q, q̇, τ, truth) as floats
        self._pending_reason: str | None = "start"
        self._drops_since = 0
        self._lead_run = 0                     # grid clock: samples in a row with frames > resync ahead
        self._prev_frame_t = 0.0               # grid clock: the previous sample's frame time, s
        self._last_ts: float | None = None
        self._first_ts: float | None = None
        self._ref_last: float | None = None
        self._intervals: deque[float] = deque(maxlen=9)
        self._start()

    # ------------------------------------------------------------------ state
    def _start(self) -> None:
        """Forget every tick (start, gap, time jump): formation starts afresh."""
        self._ticks: dict[int, _Tick] = {}
        self._decided: int | None = None
        self._grid = TickGrid()
        self._buffer: list[tuple[_Stream, float, dict[str, float]]] = []
        self._buffer_refs = 0
        self._off_grid = 0
        self._ck: int | None = None      # counter mode: newest tick, its raw counter
        self._cc = 0
        self._tk = -1                    # trigger mode: tick of the latest trigger
        self._t_trig: float | None = None
        self._window_end = np.inf
        self._trig_intervals: deque[float] = deque(maxlen=9)
        self._trig_period: float | None = None
        self._lost_ticks = 0
        for s in self._order:
            s.clear()
            s.active = True   # truth is waited for (mode time: if among the acquired frames) until it stays away
            s.misses = 0
        self._ref_last = None

    # ------------------------------------------------------------------ public
    def feed(self, msg: Any) -> list[Cycle]:
        """Take one frame (a ``can.Message``); return the samples it completed (usually none or one)."""
        stream: _Stream | None  # None in the slow path until the frame's stream is found
        values: dict[str, float] | None
        fast: Extractor | None
        c = self.counters
        c.frames += 1
        if msg.is_error_frame:
            c.error_frames += 1
            return []
        if msg.is_remote_frame:
            c.remote_frames += 1
            return []
        key = (msg.arbitration_id, msg.is_extended_id)  # (an int-like ID hashes and compares as the int)
        route = self._route.get(key)
        if route is not None:  # the common case: a used, non-trigger, non-multiplexed message
            ts = float(msg.timestamp)
            prev = self._last_ts
            data = msg.data
            # no time jump, no gap (the very tests of _continuity), the DBC's length: straight to the stream
            if (prev is not None and ts >= prev - self.backstep and ts - prev <= self.gap  # (False for NaN)
                    and len(data) == route[1]):
                if ts > prev:
                    self._last_ts = ts
                try:
                    values = route[0](data)  # (int.from_bytes reads the bytearray as it is: no copy)
                except Exception:  # noqa: BLE001 - as below
                    c.decode_errors += 1
                    return []
                if not self._closes_fast:
                    return self._take(route[2], ts, values)
                # edge "closes": _take inline (the frame waits for its tick's trigger)
                stream, joints = route[2], route[3]
                if joints:
                    seen = self.last_seen
                    for j in joints:
                        seen[j] = ts
                    floor = self._seen_floor
                    if floor is not None and ts < floor:
                        self._seen_floor = ts
                        self.fresh_until = -math.inf
                else:
                    stream.active, stream.misses = True, 0
                if stream.pending:
                    self._supersede(stream)
                stream.pending = [(ts, values)]
                return []
        elif key == self._trigger_key and self._trigger_route is not None:  # edge "closes": the tick ends here
            fast, length, stream = self._trigger_route
            ts = float(msg.timestamp)
            prev = self._last_ts
            data = msg.data
            if (prev is not None and ts >= prev - self.backstep and ts - prev <= self.gap
                    and len(data) == length):  # as the slow path below with no gap, jump or bad length
                if ts > prev:
                    self._last_ts = ts
                try:
                    values = fast(data)
                except Exception:  # noqa: BLE001 - as below
                    c.decode_errors += 1
                    return self._close_window(ts)
                self._take(stream, ts, values)
                return self._close_window(ts)
        key = (int(msg.arbitration_id), bool(msg.is_extended_id))
        known = self._ids.get(key)
        is_trigger = key == self._trigger_key
        if known is None and not is_trigger:
            in_dbc = self._in_dbc.get(key)
            if in_dbc is None:
                in_dbc = self._in_dbc[key] = self.joint_map.message_at(self.db, key[0], key[1]) is not None
            if in_dbc:
                c.unused_frames += 1
            else:
                c.unknown_ids += 1
            return []
        ts = float(msg.timestamp)
        if not math.isfinite(ts):
            c.decode_errors += 1
            return []
        out = self._continuity(ts)
        stream = values = None
        if known is not None:
            message, mux_name = known
            data = bytes(msg.data)
            if len(data) != message.length:
                c.bad_dlc += 1
                if not is_trigger:
                    return out
            else:
                try:
                    fast = self.decoders.get(key)
                    values = (fast(data) if fast is not None
                              else message.decode(data, decode_choices=False, scaling=True))
                except Exception:  # noqa: BLE001 - cantools raises DecodeError, KeyError (unknown mux), ...
                    c.decode_errors += 1
                    if not is_trigger:
                        return out
                if values is not None:
                    mux = None if mux_name is None else int(values[mux_name])
                    stream = self._streams.get((key[0], key[1], mux))
                    if stream is None and not is_trigger:
                        c.unused_frames += 1
                        return out
        if self._opens:
            if is_trigger:
                out += self._open_window(ts)
            if stream is not None and values is not None:
                out += self._take(stream, ts, values)
        else:
            if stream is not None and values is not None:
                out += self._take(stream, ts, values)
            if is_trigger:
                out += self._close_window(ts)
        return out

    def flush(self) -> list[Cycle]:
        """End of input: decide every open tick (complete → returned, else held or dropped and counted)."""
        out = self._acquire() if self._buffer else []
        for s in self._order:
            self.counters.unassigned_frames += len(s.pending)
            s.pending.clear()
        if self._ticks:
            out += self._decide_upto(max(self._ticks))
        return out

    def stale_joints(self, timeout: float) -> list[int]:
        """Indices of joints with no frame for more than ``timeout`` s before the newest frame seen."""
        if self._last_ts is None:
            return []
        now = self._last_ts
        first = self._first_ts if self._first_ts is not None else now
        floor = self._seen_floor
        if floor is not None and self._floor_first == first and floor >= now - timeout:
            self.fresh_until = _fresh_until(floor, timeout)
            return []  # even the lower bound of the oldest joint's last frame is fresh: every joint is
        floor = self._seen_floor = min(first if seen is None else seen for seen in self.last_seen)
        self._floor_first = first
        if floor >= now - timeout:
            self.fresh_until = _fresh_until(floor, timeout)
            return []
        self.fresh_until = -math.inf
        return [j for j, seen in enumerate(self.last_seen)
                if (first if seen is None else seen) < now - timeout]

    # ------------------------------------------------------------- continuity
    def _continuity(self, ts: float) -> list[Cycle]:
        prev = self._last_ts
        if prev is None:
            self._first_ts = self._last_ts = ts
            return []
        reason = None
        if ts < prev - self.backstep:
            reason = "time_jump"
        elif ts - prev > self.gap:
            reason = "gap"
        if ts > prev or reason is not None:
            self._last_ts = ts  # a stamp slightly behind the newest (merged channels) is not a jump
        if reason is None:
            return []
        out = self.flush()
        self._start()
        self._pending_reason = reason
        return out

    # ---------------------------------------------------------------- taking
    def _take(self, stream: _Stream, ts: float, values: dict[str, float]) -> list[Cycle]:
        if stream.required:
            seen = self.last_seen
            for j in stream.joints:
                seen[j] = ts
            floor = self._seen_floor
            if floor is not None and ts < floor:
                self._seen_floor = ts  # stays a lower bound of every joint's last frame time
                self.fresh_until = -math.inf
        else:
            stream.active, stream.misses = True, 0
        if self._closes:  # mode trigger, edge "closes": the frame waits for its tick's trigger
            if stream.pending:
                self._supersede(stream)
            stream.pending = [(ts, values)]
            return []
        mode = self._mode
        k: int | None  # the sample's tick (None: off the time grid)
        if stream is self._ref and mode == "counter":
            self._note_period(ts)
        if mode == "counter":
            k = self._counter_tick(int(values[str(self.sampling.counter)]))
            return self._assign(stream, k, ts, values)
        if mode == "trigger":  # edge "opens" ("closes" returned above)
            if self._t_trig is None or ts > self._window_end:
                self.counters.unassigned_frames += 1
                return []
            return self._assign(stream, self._tk, ts, values)
        if not self._grid.ready:
            self._buffer.append((stream, ts, values))
            self._buffer_refs += stream is self._ref
            if self._buffer_refs > ACQUIRE or len(self._buffer) > _BUFFER_LIMIT:
                return self._acquire()
            return []
        k = self._time_tick(stream, ts, observe=True)
        if k is None and self._off_grid >= _OFF_GRID_LIMIT:  # the sender's clock jumped: find its grid again
            out = self.flush()
            self._start()
            self.counters.regrids += 1
            return out + self._take(stream, ts, values)
        return [] if k is None else self._assign(stream, k, ts, values)

    def _supersede(self, stream: _Stream) -> None:
        """Edge "closes": a second frame of ``stream`` before the trigger — its tick's trigger never came, that
        tick is lost (counted once however many sources show it)."""
        self.counters.superseded_frames += 1
        stream.superseded += 1
        if stream.superseded > self._lost_ticks:
            self._lost_ticks = stream.superseded
            self._count_lost(self._trigger_joints)

    def _note_period(self, ts: float) -> None:
        last = self._ref_last
        self._ref_last = ts
        if last is not None and ts > last:
            self._intervals.append(ts - last)
            ordered = sorted(self._intervals)
            self.period = ordered[len(ordered) // 2]  # median (upper for an even count)

    def _counter_tick(self, value: int) -> int:
        modulo = 1 << self._counter_bits
        if self._ck is None:
            self._ck, self._cc = 0, value
            return 0
        d = (value - self._cc) % modulo
        if d > modulo // 2:
            d -= modulo       # an older tick's frame
        k = self._ck + d
        if d > 0:
            self._ck, self._cc = k, value
        return k

    def _time_tick(self, stream: _Stream, ts: float, observe: bool) -> int | None:
        grid = self._grid
        assert grid.period is not None
        x = grid.position(ts)
        if stream.offset is None:
            stream.offset = (x - round(x)) * grid.period
        pos = x - stream.offset / grid.period
        k = int(round(pos))
        frac = pos - k
        if abs(frac) > self.sampling.tolerance:
            self.counters.ambiguous_frames += 1
            if stream is self._ref and observe:
                self._off_grid += 1
            return None
        if stream is self._ref:
            self._off_grid = 0
        stream.offset += 0.05 * frac * grid.period
        if observe and stream is self._ref:
            grid.observe(k, ts)
            self.period = grid.period
        return k

    def _acquire(self) -> list[Cycle]:
        """Fix the grid from the held-back frames and replay them (mode time)."""
        buffer, self._buffer, self._buffer_refs = self._buffer, [], 0
        refs = [t for s, t, _ in buffer if s is self._ref]
        out: list[Cycle] = []
        if not refs:
            self.counters.unassigned_frames += len(buffer)
            return out
        self._grid.acquire(refs)
        grid = self._grid
        seen = {s.key for s, _, _ in buffer}
        for s in self._order:
            if not s.required:
                s.active = s.key in seen   # a truth source not on the bus is not waited for
        if grid.period is None:       # one reference frame (or all at one time): one tick
            for s, t, v in buffer:
                out += self._assign(s, 0, t, v)
            return out
        self.period = grid.period
        residuals: dict[tuple[int, bool, int | None], list[float]] = {}
        for s, t, _ in buffer:
            x = grid.position(t)
            residuals.setdefault(s.key, []).append(x - round(x))
        for s in self._order:
            if s.key in residuals:
                s.offset = float(np.median(residuals[s.key])) * grid.period
        for s, t, v in buffer:
            k = self._time_tick(s, t, observe=False)
            if k is not None:
                out += self._assign(s, k, t, v)
        return out

    # -------------------------------------------------------------- trigger
    def _note_trigger(self, ts: float) -> None:
        if self._t_trig is not None and ts > self._t_trig:
            self._trig_intervals.append(ts - self._t_trig)
            ordered = sorted(self._trig_intervals)
            self._trig_period = self.period = ordered[len(ordered) // 2]
        self._t_trig = ts

    def _open_window(self, ts: float) -> list[Cycle]:
        """edge "opens": the previous tick is over; trigger ``ts`` starts the next."""
        out = self._decide_upto(self._tk) if self._tk in self._ticks else []
        if self._t_trig is not None and self._trig_period:  # triggers lost in between: so are their ticks
            for _ in range(max(0, int(round((ts - self._t_trig) / self._trig_period)) - 1)):
                self._count_lost([])
        self._note_trigger(ts)
        self._tk += 1
        self._window_end = ts + self._trig_period if self._trig_period else np.inf
        tick = self._ticks.setdefault(self._tk, _Tick(self._tk))
        tick.t_first = ts
        return out

    def _close_window(self, ts: float) -> list[Cycle]:
        """edge "closes": trigger ``ts`` ends a tick made of every source's latest frame since the last one."""
        self._note_trigger(ts)
        self._tk += 1
        k = self._tk
        if self._closes_fast and not self._ticks:
            return self._close_fast(ts, k)
        tick = _Tick(k)
        tick.t_first = ts
        self._lost_ticks = 0
        frames = tick.frames
        first = ts
        for s in self._order:
            s.superseded = 0
            if s.pending:
                t, v = s.pending[-1]
                s.pending = []
                frames[s.key] = (t, v)
                if t < first:
                    first = t
                last = s.last_tick  # _remember, inline (once per source and tick)
                if last is None:
                    s.last_tick = k
                elif k > last:
                    s.steps.append(k - last)
                    s.last_tick = k
                s.history.append((k, t, v))
        tick.t_first = first
        if not self._ticks:  # the usual case: no other tick waits, this one is decided at once
            self._decided = k if self._decided is None else max(self._decided, k)
            cycle = self._decide(tick)
            return [] if cycle is None else [cycle]
        self._ticks[k] = tick
        return self._decide_upto(k)

    def _close_fast(self, ts: float, k: int) -> list[Cycle]:
        """:meth:`_close_window` when no other tick waits (always, in this mode, unless a caller mixes
        paths): one pass over the sources; a tick every source sent is built at once (what :meth:`_decide`
        does with every frame there: no hold, nothing missing), any other goes through :meth:`_decide`."""
        self._lost_ticks = 0
        first = ts
        cycle: Cycle | None  # _decide may hold the tick back
        taken: list[tuple[_Stream, float, dict[str, float]]] = []
        # (what _remember keeps besides the history — last_tick and steps, a source's stride — is read only
        # by _due and _max_age of the other modes: not kept here)
        for s in self._order:
            s.superseded = 0
            pending = s.pending
            if pending:
                t, v = pending[-1]
                s.pending = []
                taken.append((s, t, v))
                if t < first:
                    first = t
                s.history.append((k, t, v))
        self._decided = k if self._decided is None else max(self._decided, k)
        if len(taken) == len(self._order):
            cycle = self._emit(self._fill(*[v for _, _, v in taken]), first, 0)
            return [cycle]
        tick = _Tick(k)
        tick.t_first = first
        for s, t, v in taken:
            tick.frames[s.key] = (t, v)
        cycle = self._decide(tick)
        return [] if cycle is None else [cycle]

    # ------------------------------------------------------------- grouping
    def _remember(self, s: _Stream, k: int, ts: float, values: dict[str, float]) -> None:
        if s.last_tick is not None and k > s.last_tick:
            s.steps.append(k - s.last_tick)
        if s.last_tick is None or k > s.last_tick:
            s.last_tick = k
        s.history.append((k, ts, values))

    def _count_lost(self, joints: list[int]) -> None:
        self.counters.dropped_cycles += 1
        self._drops_since += 1
        for j in joints:
            self.counters.missing[self.joint_map.joints[j].name] += 1

    def _due(self, s: _Stream, k: int) -> bool:
        if not (s.required or s.active):
            return False
        if s.last_tick is None:
            return True
        return (k - s.last_tick) % s.stride == 0

    def _assign(self, s: _Stream, k: int, ts: float, values: dict[str, float]) -> list[Cycle]:
        c = self.counters
        if self._decided is not None and k <= self._decided:
            c.late_frames += 1
            return []
        tick = self._ticks.get(k)
        if tick is None:
            tick = self._ticks[k] = _Tick(k)
        if s.key in tick.frames:
            tick.ambiguous = True
            c.ambiguous_frames += 1
            return []
        tick.frames[s.key] = (ts, values)
        tick.t_first = min(tick.t_first, ts)
        self._remember(s, k, ts, values)
        out: list[Cycle] = []
        lost = [i for i, t in self._ticks.items() if i < k and s.key not in t.frames and self._due(s, i)]
        if lost:
            out += self._decide_upto(max(lost))
        if all(key in tick.frames for key in self._streams if self._due(self._streams[key], k)):
            out += self._decide_upto(k)
        elif self._ticks and k - min(self._ticks) > HORIZON:  # a source went silent: bound what waits
            out += self._decide_upto(k - HORIZON)
        return out

    def _decide_upto(self, k: int) -> list[Cycle]:
        out = []
        for i in sorted(i for i in self._ticks if i <= k):
            cycle = self._decide(self._ticks.pop(i))
            if cycle is not None:
                out.append(cycle)
        self._decided = k if self._decided is None else max(self._decided, k)
        return out

    def _max_age(self, s: _Stream) -> float:
        if self.sampling.max_age is not None:
            return self.sampling.max_age
        if self.sampling.mode == "time" and s.stride > 1 and self._grid.period is not None:
            return 1.5 * s.stride * self._grid.period
        return -1.0

    def _decide(self, tick: _Tick) -> Cycle | None:
        c = self.counters
        if tick.ambiguous or not tick.frames:
            c.dropped_cycles += 1
            self._drops_since += 1
            return None
        got: list[tuple[_Stream, dict[str, float]]] = []
        missing: list[_Stream] = []
        truth_lost = False
        held = 0
        held_ages: list[float] = []
        frames = tick.frames
        for s in self._order:
            frame = frames.get(s.key)
            if frame is not None:
                got.append((s, frame[1]))
                continue
            old = next(((t, v) for k, t, v in reversed(s.history) if k < tick.k), None)
            age = np.inf if old is None else tick.t_first - old[0]
            if old is not None and age <= self._max_age(s):
                got.append((s, old[1]))
                held += 1
                held_ages.append(float(age))
            elif s.required:
                missing.append(s)
            elif s.active:
                truth_lost = True
                s.misses += 1
                if s.misses >= TRUTH_PATIENCE:
                    s.active = False
        if missing:
            self._count_lost(sorted({j for s in missing for j in self._joints_of[s.key]}))
            return None
        c.held_values += held
        if held_ages:
            c.held_max_age_s = max(c.held_max_age_s, max(held_ages))
        if truth_lost:
            c.truth_missing += 1
        return self._build(got, tick.t_first, held)

    def _ahead(self, interval: float, period: float) -> bool:
        """Grid clock, the frames more than ``resync`` s ahead of the grid: whether to re-anchor now
        (``interval``: frame time since the previous sample's, s). Only once they stayed that far ahead
        :data:`RESYNC_AFTER` samples in a row at the sender's pace: ticks lost without trace leave a lead
        that stays, while a stalled sender's backlog comes in a burst (intervals under ¾ period) that closes
        it — re-anchoring there would put the whole stall into one sample interval, and the observers would
        see a jump no arm made (false alarms)."""
        if interval < 0.75 * period:
            self._lead_run = 0
            return False
        self._lead_run += 1
        if self._lead_run < RESYNC_AFTER:
            return False
        self._lead_run = 0
        return True

    def _jumped(self, prev: list[float], q: list[float], dt: float) -> bool:
        """Whether ``q`` lies more than ``jump`` rad from where the previous sample (``prev``: its q, then its
        q̇ when the map has velocity, as floats) moving at its velocity is after ``dt`` s. After a clock
        resync both the frame time and the counted ticks are tried: a sender that stalled (frames late, no
        tick lost) is not an arm that restarted."""
        n = self.n
        if not self._has_velocity:
            off = [abs(a - b) for a, b in zip(q, prev, strict=False)]  # (zip takes prev's first n)
        else:
            off = [abs(a - (b + v * dt)) for a, b, v in zip(q, prev, prev[n:2 * n], strict=False)]
        total = sum(off)  # NaN exactly when one is (every term is >= 0: no inf − inf)
        if total != total:
            return False  # as NumPy's max: a NaN hides every other joint
        return max(off) > self.jump

    def _build(self, got: list[tuple[_Stream, dict[str, float]]], t_first: float, held: int) -> Cycle:
        n = self.n
        flat = [math.nan] * (4 * n)
        layout = self._flat
        for s, values in got:
            for i, sig, gain, offset in layout[s.key]:
                flat[i] = gain * float(values[sig]) + offset
        return self._emit(flat, t_first, held)

    def _emit(self, flat: list[float], t_first: float, held: int) -> Cycle:
        """The sample of the rows ``flat`` (q, q̇, τ, truth of every joint as floats, NaN where none), tick
        time ``t_first`` (s): the clock, the continuity checks, the counters."""
        n = self.n
        arr = np.array(flat).reshape(4, n)
        t = round(t_first, 6)  # to 1 µs (correctly rounded, as float(f"{t_first:.6f}"))
        grid = self.grid_period
        dt_ticks = None  # the time the counted ticks span (grid clock only)
        prev = self._prev
        interval, self._prev_frame_t = t - self._prev_frame_t, t  # frame time since the previous sample's
        if grid is not None and prev is not None and self._pending_reason is None:
            dt_ticks = grid * (1 + self._drops_since)
            t_grid = round(prev.t + dt_ticks, 6)
            lead = t - t_grid
            if lead > self.resync and self._ahead(interval, grid):  # ticks lost without trace: jump ahead
                self.counters.clock_resyncs += 1
            else:  # late frames (stalls, bursts) stay on the grid: the grid never runs backwards
                if lead <= self.resync:
                    self._lead_run = 0
                t = t_grid
        else:
            self._lead_run = 0
        drops, self._drops_since = self._drops_since, 0
        q_list = flat[:n]
        reason = self._pending_reason
        if reason is None and prev is not None:
            dt = t - prev.t
            if dt <= 0:
                reason = "time_jump"
            else:
                before = self._prev_flat
                if self._jumped(before, q_list, dt) and (dt_ticks is None or self._jumped(before, q_list, dt_ticks)):
                    reason = "restart"
        irregular = (reason is None and grid is None and prev is not None and self.period is not None
                      and abs(t - prev.t - self.period * (1 + drops)) > 0.5 * self.period)
        if irregular:
            self.counters.irregular_intervals += 1
        if reason is not None:
            if reason == "time_jump":
                self.counters.time_jumps += 1
            elif reason == "gap":
                self.counters.gaps += 1
            elif reason == "restart":
                self.counters.restarts += 1
        self._pending_reason = None
        ref = arr[3] if self._has_truth and not any(map(math.isnan, flat[3 * n:])) else None
        # a Cycle made without the frozen dataclass's field-by-field __init__ (~5 µs a sample): same fields
        cycle = _new(Cycle)
        cycle.__dict__.update(t=t, q=arr[0], qd=arr[1] if self._has_velocity else None, tau=arr[2],
                              tau_ext_ref=ref, index=self.counters.cycles, reset=reason is not None,
                              reason=reason, held=held, state=arr[:3], irregular=irregular)
        self._prev_flat = flat
        self.counters.cycles += 1
        self._prev = cycle
        return cycle
