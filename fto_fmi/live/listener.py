"""The live listener: CAN frames → :class:`CycleAssembler` → :class:`StreamingEstimator` → detection.

:class:`LiveEstimator` is a python-can ``Listener`` (give it to a ``can.Notifier``): every frame goes
through the cycle assembler; every completed cycle through the streaming observers (re-initialised when
the assembler flags a reset), the streaming collision detector, and optionally back onto the bus as
estimate/alarm frames, to a recorder and to a callback. :func:`run` owns the bus: it opens it, runs the
Notifier, reconnects with exponential back-off when the bus goes away, and stops on a duration or an event.

Latency is measured from the moment the frame that completed a cycle was assembled (``perf_counter`` read
once per completed cycle, not per frame: in a User-Mode Linux guest every clock read is a system call) to
the estimate of that cycle, in a fixed 1 µs histogram (bounded memory).

The lag behind the bus (:mod:`fto_fmi.live.lag`: bus time of the newest frame received, or the host clock
when it shows a backlog, minus the time of the sample being estimated) is measured per sample, shown in the
status and the summary. A sample counts as **fresh** for the lag meter (its frames were the newest on the
bus) when the listener waited for them: at least :data:`FRESH_GAP` periods passed between the end of the
previous cycle's work and the frame that completed this one, and (where the system counts them, Linux) the
receiving thread blocked in between (a voluntary context switch: the socket was empty) — a thread the OS
merely descheduled while frames were queued has not waited for them. (The switch counter, a system call, is
read only at a cycle the idle time already calls fresh; the cycle after one that did not read it cannot count
as fresh: working off a backlog costs no system call per cycle.)

Stale joints are asked of the assembler only when one may be: while every joint's last frame lies within the
timeout of the newest frame, the assembler says until when (``fresh_until``), and frames before then need no
check. Above ``max_lag`` (default 50 ms) the
listener warns (a ``lag`` event) and marks the alarms it raises meanwhile unreliable (``reliable: false``
on detection events, the ``unreliable`` bit of ``FTO_ALARM``, counted). Alarms raised within ``RESETTLE`` s
of a sample the assembler flags irregular
(its interval off the period: frames stamped on arrival by a late, bursty sender, so the observers
integrated over wrong time steps) are marked unreliable the same way, and an ``irregular_timing`` event is
noted; ``listen --rate`` (the grid clock) avoids it.

Error frames (SocketCAN reports bus errors, bus-off, controller problems as frames with ``CAN_ERR_FLAG``)
are counted, in total and per error class of ``linux/can/error.h``; the first of each class is noted as a
``bus_error_frame`` event. Frames the kernel dropped because the listener's receive buffer was full are
counted when the bus reports them (``rx_overflows``, :class:`~fto_fmi.live.socketcan.BatchedSocketcanBus`).
"""

from __future__ import annotations

import errno
import resource
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import can
import numpy as np

from ..detect import LEVELS, Detector, DetectorConfig, Episode, Event, Thresholds, score_detection
from ..errors import CoreError, FtoError, SampleError
from ..pipeline import RESETTLE, StreamingEstimator
from ..plausibility import StreamMonitor
from .assembler import Cycle, CycleAssembler
from .fast_frames import GroupedEncoder
from .lag import MAX_LAG, LagMeter, LatencyStats
from .protocol import ESTIMATE_MESSAGES, alarm_frame
from .timeline import event_timeline

#: Reference |τ_d| (N·m) above which the truth counts as a collision episode when scoring detection.
TRUTH_LEVEL = 0.1
#: Idle time before the frame that completes a cycle, in cycle periods, from which the cycle counts as fresh
#: (the listener was waiting for its frames: see :mod:`fto_fmi.live.lag`). Working off a backlog, the time
#: between cycles is only the reading of the next cycle's queued frames (~0.2 ms for a Panda cycle over the
#: bridge, far less over SocketCAN).
FRESH_GAP = 0.5
def voluntary_switches() -> int:
    """Voluntary context switches of the calling thread so far (it blocked: in a read of an empty socket, on
    a lock); Linux (``RUSAGE_THREAD``)."""
    return int(resource.getrusage(resource.RUSAGE_THREAD).ru_nvcsw)


#: The counter of :func:`voluntary_switches` where the system has one, else None (the idle time alone).
WAITS: Callable[[], int] | None = voluntary_switches if hasattr(resource, "RUSAGE_THREAD") else None
#: The switch counter's mark after a cycle that did not read it: (no thread, no count) — the next cycle cannot
#: count as fresh.
_NO_WAITS = (0, -1)
#: Listener notes kept for the summary (memory stays bounded on long runs; the rest are only counted).
MAX_EVENTS = 10_000
#: errno of a send that means the interface itself is gone (down, removed): reconnect, as for a failed read.
BUS_GONE = (errno.ENETDOWN, errno.ENODEV, errno.ENXIO, errno.ENETUNREACH)
#: Error classes of a SocketCAN error frame (bits of its CAN ID, ``linux/can/error.h``).
ERROR_CLASSES: dict[int, str] = {
    0x001: "tx_timeout", 0x002: "lost_arbitration", 0x004: "controller", 0x008: "protocol",
    0x010: "transceiver", 0x020: "no_ack", 0x040: "bus_off", 0x080: "bus_error", 0x100: "restarted",
    0x200: "error_counters",
}


def error_classes(msg: can.Message) -> list[str]:
    """Names of the error classes an error frame reports (``unspecified`` when no class bit is set)."""
    bits = int(msg.arbitration_id)
    names = [name for bit, name in ERROR_CLASSES.items() if bits & bit]
    return names or ["unspecified"]


class Recorder(Protocol):
    """Where a listener writes decoded joint states, estimates and events (e.g. an MCAP file)."""

    def write_cycle(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                    tau_ext_ref: np.ndarray | None, estimates: dict[str, np.ndarray]) -> None: ...

    def write_event(self, t: float, event: dict[str, object]) -> None: ...

    def close(self) -> None: ...


@dataclass
class LiveCounters:
    """What the listener itself counted (the assembler has its own counters)."""

    estimates: int = 0
    resets: int = 0
    divergences: int = 0  #: samples on which an observer diverged (re-initialised at the next one)
    bus_errors: int = 0
    reconnects: int = 0
    processing_errors: int = 0
    joint_timeouts: int = 0
    frames_sent: int = 0
    send_errors: int = 0
    error_frames: int = 0   #: error frames received (their classes are in ``LiveEstimator.error_classes``)
    fd_frames: int = 0      #: CAN FD frames received
    rx_overflows: int = 0   #: frames the kernel dropped: the receive buffer was full (SocketCAN only)
    lag_warnings: int = 0   #: times the lag behind the bus went above its limit
    unreliable_alarms: int = 0  #: alarm changes (contact, collision, back to none) raised while lagging
    #: or within RESETTLE s of an irregular sample interval (frames stamped on arrival came late or in a
    #: burst: the sample times, hence the estimates, are off; the assembler counts irregular_intervals)


class LiveEstimator(can.Listener):
    """Frames in, estimates and events out (see the module docstring).

    ``estimator`` works in the robot's joint order; the joint map's joints are mapped onto it by name (the
    robot may model a subset of them).
    The first observer of the estimator drives detection, alarms and the estimate frames.
    ``joint_timeout``: s without frames of a joint before a joint-timeout alarm. ``max_lag``: s of lag
    behind the bus (:mod:`fto_fmi.live.lag`) above which the listener warns and marks its alarms
    unreliable; ``lag_host``: judge the lag by the host clock too (live; False: by the frames' timestamps
    alone, e.g. for a replay faster than real time); ``host_clock``: that clock (s, default the wall clock,
    the one SocketCAN and the bridge stamp frames with); ``clock``: the monotonic clock of the latency and
    of the idle time before a cycle (s, default ``time.perf_counter``); ``waits``: a counter that grows when
    the receiving thread blocks (default :data:`WAITS`; None: judge freshness by the idle time alone).
    """

    def __init__(self, assembler: CycleAssembler, estimator: StreamingEstimator, *,
                 detector: DetectorConfig | None = None, joint_timeout: float = 0.05,
                 send: bool = False, recorder: Recorder | None = None,
                 on_estimate: Callable[[float, dict[str, np.ndarray]], None] | None = None,
                 max_lag: float = MAX_LAG, lag_host: bool = True,
                 host_clock: Callable[[], float] | None = None,
                 clock: Callable[[], float] = time.perf_counter,
                 waits: Callable[[], int] | None = WAITS) -> None:
        self.assembler = assembler
        self.estimator = estimator
        robot_names = tuple(estimator.robot.joint_names)
        map_names = assembler.joint_map.joint_names
        if not set(robot_names) <= set(map_names):
            raise SampleError(f"listen: the robot's joints {list(robot_names)} are not all in the joint map "
                              f"{list(map_names)}; rename them in the joint map or choose --joints")
        self.joint_names = robot_names
        self._order = np.array([map_names.index(name) for name in robot_names])
        self._reorder = not np.array_equal(self._order, np.arange(len(map_names)))
        self.primary = estimator.observers[0].name
        self.detector = Detector(robot_names, detector)
        self.plausibility = StreamMonitor(robot_names)  # frozen signals, ranges, intervals, per 1000 cycles
        n = len(robot_names)
        self._truth = Detector(robot_names, DetectorConfig(
            thresholds=Thresholds.explicit(n, TRUTH_LEVEL, TRUTH_LEVEL, hysteresis=1.0)))
        self._truth_seen = False
        self.joint_timeout = float(joint_timeout)
        self.send = send
        self.bus: can.BusABC | None = None
        self.recorder = recorder
        self.on_estimate = on_estimate
        self.counters = LiveCounters()
        self.latency = LatencyStats()
        self.bus_latency = LatencyStats(limit=1.0)
        if not (np.isfinite(max_lag) and max_lag > 0):
            raise SampleError(f"listen: the lag limit must be > 0 s, got {max_lag}")
        self.lag = LagMeter(max_lag)
        self.lag_host = bool(lag_host)
        self.host_clock = host_clock
        self._clock = clock
        self._idle_from = -np.inf  # clock time the last cycle's processing ended (s)
        self._waits = waits
        self._waits_seen: tuple[int, int] = _NO_WAITS  # (thread id, its wait count) at the previous cycle
        self.events: list[dict[str, object]] = []
        self.events_omitted = 0
        #: detection events raised so far, by level (the status line's alarm count)
        self.alarm_counts: dict[str, int] = {level: 0 for level in LEVELS}
        self.error_classes: dict[str, int] = {}
        self._rate_mark: tuple[float, int] = (time.monotonic(), 0)
        self.last: dict[str, np.ndarray] = {}
        self.alarm = "none"
        self.stale: list[int] = []
        self.bus_failed = threading.Event()
        self.last_error: str | None = None
        self._alarm_counter = 0
        self._estimate_encoder: GroupedEncoder | None = None
        self._prev_q: np.ndarray | None = None
        self._prev_t: float | None = None
        self._blank_until = -np.inf  # s: samples before it re-settle after a reset (detection off)
        #: s: until then the sample times are suspect (an irregular interval: a burst stamped on arrival,
        #: the observers integrated over the wrong time steps) and alarms are marked unreliable
        self._timing_until = -np.inf
        self._timing_suspect = False
        self._lock = threading.Lock()
        self.started = time.monotonic()
        self._wall = time.time() - clock()  # wall clock = clock + this (one read a cycle)
        #: absolute time (µs, the bus clock) of the first cycle; times in estimates and events are relative
        self.t0_us: int | None = None

    # -------------------------------------------------------------- can.Listener
    def on_message_received(self, msg: can.Message) -> None:
        """One frame from the Notifier: assemble, estimate every completed cycle, check stale joints."""
        with self._lock:
            try:
                if msg.is_error_frame:
                    self._error_frame(msg)
                elif msg.is_fd:
                    self.counters.fd_frames += 1
                stamp = float(msg.timestamp)
                lag = self.lag
                if stamp > lag.newest:
                    lag.newest = stamp
                assembler = self.assembler
                cycles = assembler.feed(msg)
                if cycles:
                    arrival = self._clock()
                    period = assembler.period
                    fresh = period is not None and arrival - self._idle_from >= FRESH_GAP * period
                    if self._waits is not None:  # and the thread blocked meanwhile (not just descheduled)
                        if fresh:
                            seen = (threading.get_ident(), self._waits())
                            fresh = seen[0] == self._waits_seen[0] and seen[1] != self._waits_seen[1]
                            self._waits_seen = seen
                        else:  # no idle time: not fresh whatever the count; working off a backlog, spare the
                            # system call — the next cycle is judged from its own count on (not fresh either)
                            self._waits_seen = _NO_WAITS
                    for cycle in cycles:  # (more than one: held-back cycles, read long ago: not fresh)
                        self._process(cycle, arrival, stamp, fresh=fresh)
                        fresh = False
                # stale joints: asked only when one may be (every joint's last frame is within the timeout of
                # the newest frame until assembler.fresh_until) or some are
                if self.stale or stamp > assembler.fresh_until:
                    self._check_stale(stamp)
            except Exception as exc:  # noqa: BLE001 - must not reach the Notifier (it would look like a bus fault)
                self.counters.processing_errors += 1
                self.last_error = str(exc) if isinstance(exc, FtoError) else f"{type(exc).__name__}: {exc}"

    def _error_frame(self, msg: can.Message) -> None:
        """Count an error frame by class; note the first of each class."""
        self.counters.error_frames += 1
        t = self._relative(float(msg.timestamp)) if self.t0_us is not None else 0.0
        for name in error_classes(msg):
            seen = self.error_classes.get(name, 0)
            self.error_classes[name] = seen + 1
            if seen == 0:
                self._note(t, {"kind": "bus_error_frame", "class": name, "data": bytes(msg.data).hex()})

    def on_error(self, exc: Exception) -> None:
        """The bus failed under the Notifier: count it and let :func:`run` reconnect."""
        self._bus_gone(exc)
        time.sleep(0.01)  # the Notifier retries recv() at once; don't spin until run() stops it

    def _bus_gone(self, exc: Exception) -> None:
        if not self.bus_failed.is_set():  # one failure counts once, however often recv() or send() fail
            self.counters.bus_errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            self.bus_failed.set()

    # ----------------------------------------------------------------- process
    def _relative(self, t: float) -> float:
        """Cycle time (absolute, s) → s since the first cycle, exactly as the CAN-log reader computes it
        (integer µs → ns → float64 / 1e9), so live and logged runs are bit-identical."""
        t_us = int(round(t * 1e6))
        if self.t0_us is None:
            self.t0_us = t_us
            if self.recorder is not None and hasattr(self.recorder, "t0_ns"):
                self.recorder.t0_ns = t_us * 1000
        return float((t_us - self.t0_us) * 1000) / 1e9

    def _process(self, cycle: Cycle, arrival: float, stamp: float, live: bool = True, fresh: bool = False) -> None:
        t = self._relative(cycle.t)
        if cycle.reset:
            if cycle.reason != "start":
                self.counters.resets += 1
                self._note(t, {"kind": "observer_reset", "reason": cycle.reason})
            self.estimator.reset()
            self._prev_q = None
            if cycle.reason != "start":  # as the batch detector: no alarm while the observers re-settle
                self._blank_until = t + RESETTLE
        if cycle.irregular:
            if t >= self._timing_until:
                self._note(t, {"kind": "irregular_timing", "interval_s": None if self._prev_t is None
                               else round(t - self._prev_t, 6), "period_s": self.assembler.period})
            self._timing_until = t + RESETTLE
        self._timing_suspect = t < self._timing_until
        order = self._order
        q, tau = (cycle.q[order], cycle.tau[order]) if self._reorder else (cycle.q, cycle.tau)
        if cycle.qd is not None:
            qd = cycle.qd[order] if self._reorder else cycle.qd
        elif self._prev_q is None or self._prev_t is None:
            qd = np.zeros_like(q)  # backward difference, q̇[0] = 0 (as the log readers derive it)
        else:
            qd = (q - self._prev_q) / (t - self._prev_t)
        self._prev_q, self._prev_t = q, t
        state = cycle.state if cycle.state is not None and cycle.qd is not None and not self._reorder else None
        found = self.plausibility.feed(t, q, qd, tau, state)  # (the assembler's rows: one copy)
        for finding in found:
            self._note(t, {"kind": "implausible", "key": finding.key, "message": finding.message})
        try:
            if state is not None:
                est = self.estimator.step(t, q, qd, tau, state)
            else:
                est = self.estimator.step(t, q, qd, tau)
        except CoreError as exc:  # the observer diverged on this sample: start afresh from the next one
            self.counters.divergences += 1
            self.last_error = str(exc)
            self._note(t, {"kind": "observer_reset", "reason": "diverged"})
            self.estimator.reset()
            self._prev_q = None
            return
        primary = est[self.primary]
        changed = self.detector.feed(t, primary, blank=t < self._blank_until)
        done = self._clock()
        self._idle_from = done
        self.latency.add(done - arrival)
        now = self._wall + done
        lag = now - stamp
        if 0.0 <= lag < 10.0:
            self.bus_latency.add(lag)
        host = None
        if live and self.lag_host:
            host = now if self.host_clock is None else self.host_clock()
        change = self.lag.sample(cycle.t, host, fresh)
        if change is not None:
            self._lag_changed(t, change)
        self.counters.estimates += 1
        self.last = est
        if cycle.tau_ext_ref is not None:
            self._truth_seen = True
            self._truth.feed(t, cycle.tau_ext_ref[order] if self._reorder else cycle.tau_ext_ref)
        for ev in changed:
            self._on_event(ev)
        if self.send and self.bus is not None:
            self._send(self._estimate_frames(now, primary))
        if self.recorder is not None:
            self.recorder.write_cycle(t, q, qd, tau, None if cycle.tau_ext_ref is None
                                      else cycle.tau_ext_ref[order], est)
        if self.on_estimate is not None:
            self.on_estimate(t, est)

    def _estimate_frames(self, t: float, tau_ext: np.ndarray) -> list[can.Message]:
        """:func:`~fto_fmi.live.protocol.estimate_frames` of the estimate (N·m, [n]) at ``t`` (s), byte for byte,
        through an encoder made at the first estimate (:mod:`fto_fmi.live.fast_frames`)."""
        encoder = self._estimate_encoder
        if encoder is None or encoder.n != len(tau_ext):
            encoder = self._estimate_encoder = GroupedEncoder(self.assembler.db, ESTIMATE_MESSAGES, "tau_ext",
                                                              len(tau_ext))
        return encoder.frames(t, tau_ext)

    def _lag_changed(self, t: float, change: str) -> None:
        """The lag went above its limit (warn: alarms from now on are unreliable) or back below half of it."""
        lag = self.lag
        if change == "over":
            self.counters.lag_warnings += 1
        self._note(t, {"kind": "lag", "phase": change, "lag_ms": round(float(lag.current or 0.0) * 1e3, 3),
                       "limit_ms": round(lag.limit * 1e3, 3)})

    def _on_event(self, ev: Event) -> None:
        started = ev.end is None
        reliable = not (self.lag.lagging or self._timing_suspect)
        if started:
            self.alarm_counts[ev.level] += 1
        self._note(ev.onset if started else float(ev.end or ev.onset),
                   {"kind": "detection", "phase": "onset" if started else "end", **ev.to_dict(),
                    "reliable": reliable})
        open_levels = [e for e in self.detector.finish()]
        level = "collision" if any(e.level == "collision" for e in open_levels) else (
            "contact" if open_levels else "none")
        if level != self.alarm:
            self.alarm = level
            if not reliable:
                self.counters.unreliable_alarms += 1
            top = max(open_levels, key=lambda e: abs(e.peak), default=None)
            self._send_alarm(ev.onset, level, None if top is None else top.joint,
                             0.0 if top is None else top.peak)

    def _check_stale(self, now: float) -> None:
        stale = self.assembler.stale_joints(self.joint_timeout)
        if stale == self.stale:
            return
        t = now
        if stale and not self.stale:
            self.counters.joint_timeouts += 1
        names = [self.assembler.joint_map.joint_names[j] for j in stale]
        t = self._relative(t) if self.t0_us is not None else 0.0
        self._note(t, {"kind": "joint_timeout" if stale else "joints_reporting", "joints": names})
        self.stale = stale
        self._send_alarm(t, "joint_timeout" if stale else self.alarm, None, 0.0)

    def _note(self, t: float, event: dict[str, object]) -> None:
        record = {"t": t, **event}
        if len(self.events) < MAX_EVENTS:
            self.events.append(record)
        else:
            self.events_omitted += 1
        if self.recorder is not None:
            self.recorder.write_event(t, record)

    def resync_clock(self) -> None:
        """Re-read the offset of the wall clock from the listener's clock (run() does it every 50 ms)."""
        self._wall = time.time() - self._clock()

    def announce(self) -> None:
        """With ``send``: put the current alarm state on the bus (:func:`run` does it on every (re)connect
        and every second, a heartbeat: an arm or ``sim-arm --wait-for-listener`` knows a listener is there)."""
        with self._lock:
            self._send_alarm(time.time(), "joint_timeout" if self.stale else self.alarm, None, 0.0)

    def _send_alarm(self, t: float, state: str, joint: int | None, peak: float) -> None:
        if not (self.send and self.bus is not None):
            return
        self._alarm_counter += 1
        self._send([alarm_frame(self.assembler.db, time.time(), state, joint, peak, self.stale,
                                self._alarm_counter, unreliable=self.lag.lagging or self._timing_suspect)])

    def _send(self, frames: list[can.Message]) -> None:
        assert self.bus is not None
        for frame in frames:
            try:
                self.bus.send(frame)
                self.counters.frames_sent += 1
            except can.CanError as exc:
                self.counters.send_errors += 1
                if getattr(exc, "error_code", None) in BUS_GONE:
                    # SocketCAN reports an interface going down once, to whichever call comes first: a send
                    # that meets it means the same as a failed read (reconnect)
                    self._bus_gone(exc)
                    return

    # ------------------------------------------------------------------ views
    def finish(self) -> None:
        """End of input: close the open cycle and process it."""
        with self._lock:
            arrival = self._clock()
            for cycle in self.assembler.flush():
                self._process(cycle, arrival, cycle.t, live=False)
            if self.recorder is not None:  # events still on at the end: recorded with end = None
                for ev in self.detector.finish():
                    self.recorder.write_event(ev.onset, {"kind": "detection", "phase": "open", **ev.to_dict()})

    def detection_score(self) -> dict[str, object] | None:
        """Detection delays / misses / false alarms against the truth frames (None without truth)."""
        if not self._truth_seen:
            return None
        episodes = [Episode(e.joint, e.onset, e.end, e.peak, e.onset_index, e.end_index or -1)
                    for e in self._truth.events() if e.level == "collision"]
        return score_detection(self.detector.events(), episodes, self.joint_names)  # type: ignore[return-value]

    def status(self) -> dict[str, object]:
        """A snapshot for the status line: counts, cycles/s, latency, lag, the last estimate, the alarm state
        and the alarms raised so far (detection events by level)."""
        with self._lock:
            a = self.assembler.counters
            now = time.monotonic()
            mark_t, mark_n = self._rate_mark
            rate = (a.cycles - mark_n) / (now - mark_t) if now > mark_t else 0.0
            self._rate_mark = (now, a.cycles)
            return {"elapsed": now - self.started, "frames": a.frames, "cycles": a.cycles, "rate_hz": rate,
                    "dropped": a.dropped_cycles, "unknown": a.unknown_ids, "bad_dlc": a.bad_dlc,
                    "p99_ms": self.latency.describe()["p99_ms"], "alarm": self.alarm,
                    "alarms": dict(self.alarm_counts),
                    "lag_ms": None if self.lag.current is None else self.lag.current * 1e3,
                    "lagging": self.lag.lagging,
                    "stale": [self.assembler.joint_map.joint_names[j] for j in self.stale],
                    "tau_ext": None if not self.last else self.last[self.primary].tolist(),
                    "reconnects": self.counters.reconnects}

    def summary(self) -> dict[str, object]:
        """Everything counted, latency p50/p99/max, events and the detection score, as JSON-ready data.

        ``timeline``: the events in time order, each detection event once with its end, duration and real
        peak (:mod:`fto_fmi.live.timeline`); ``events`` keeps the raw notes (onset and end separately)."""
        with self._lock:
            a = self.assembler.counters
            detections = [e.to_dict() for e in self.detector.events()]
            return {
                "joints": list(self.joint_names), "observers": [o.name for o in self.estimator.observers],
                "primary": self.primary, "duration_s": time.monotonic() - self.started,
                "assembler": a.as_dict(), "listener": self.counters.__dict__.copy(),
                "period_s": self.assembler.period,
                "t0_s": None if self.t0_us is None else self.t0_us * 1e-6,
                "latency": self.latency.describe(), "bus_latency": self.bus_latency.describe(),
                "lag": self.lag.describe(),
                "thresholds": None if self.detector.thresholds is None
                else self.detector.thresholds.describe(self.joint_names),
                "events": list(self.events), "events_omitted": self.events_omitted,
                "error_classes": dict(self.error_classes),
                "detections": detections,
                "timeline": event_timeline(self.events, detections),
                "alarms": dict(self.alarm_counts),
                "detection_score": self.detection_score(),
                "last_error": self.last_error,
                "plausibility": dict(self.plausibility.counters),
            }


def _shutdown(bus: can.BusABC, timeout: float = 2.0) -> None:
    """Shut a bus down without letting a dead connection hang the caller for more than ``timeout`` s."""
    worker = threading.Thread(target=lambda: _quiet(bus.shutdown), daemon=True)
    worker.start()
    worker.join(timeout)


def _quiet(func: Callable[[], Any]) -> None:
    try:
        func()
    except Exception:  # noqa: BLE001 - a failing shutdown of a dead bus is expected
        pass


def _drain(bus: can.BusABC, listener: LiveEstimator, limit: int = 1_000_000, seconds: float = 5.0,
           also: Sequence[Callable[[can.Message], None]] = ()) -> None:
    """Before a failed bus is closed, hand the listener what it still holds: SocketCAN reports an interface
    going down at once, ahead of the frames already queued in the socket (a slow listener's backlog),
    which closing the socket would throw away (``also`` get them too). Bounded by ``limit`` frames and
    ``seconds``."""
    deadline = time.monotonic() + seconds
    for _ in range(limit):
        try:
            msg = bus.recv(0.0)
        except Exception:  # noqa: BLE001 - the failure itself, again: nothing more to read
            return
        if msg is None or time.monotonic() > deadline:
            return
        listener.on_message_received(msg)
        for other in also:
            other(msg)


def run(open_bus: Callable[[], can.BusABC], listener: LiveEstimator, *, duration: float | None = None,
        stop: threading.Event | None = None, on_status: Callable[[dict[str, object]], None] | None = None,
        status_every: float = 0.5, backoff: tuple[float, float] = (0.1, 5.0),
        heartbeat: float = 1.0, idle: float | None = None,
        also: Sequence[Callable[[can.Message], None]] = ()) -> LiveEstimator:
    """Listen until ``duration`` s passed, ``stop`` is set or (with ``idle``) no frame came for ``idle`` s
    once frames have come; reconnect (back-off from ``backoff[0]`` doubling to ``backoff[1]`` s) when
    opening or reading the bus fails. With ``listener.send`` the alarm state goes on the bus at every
    connect and every ``heartbeat`` s. ``also``: more receivers of every frame (after the listener, on the
    Notifier's thread, e.g. :class:`fto_fmi.live.frame_log.FrameLog`'s ``write``; they must not raise).
    Returns the listener (ask it for a summary)."""
    stop = stop or threading.Event()
    deadline = None if duration is None else time.monotonic() + duration
    seen = [0, time.monotonic()]  # frames counted so far, when that count last changed

    def remaining() -> float:
        now = time.monotonic()
        if idle is not None:
            frames = listener.assembler.counters.frames
            if frames != seen[0]:
                seen[0], seen[1] = frames, now
            elif frames > 0 and now - seen[1] >= idle:
                return 0.0  # the bus went quiet: done
        return np.inf if deadline is None else deadline - now

    delay = backoff[0]
    connected = False
    while not stop.is_set() and remaining() > 0:
        try:
            bus = open_bus()
        except Exception as exc:  # noqa: BLE001 - any interface may fail in its own way
            listener.counters.bus_errors += 1
            listener.last_error = f"{type(exc).__name__}: {exc}"
            stop.wait(min(delay, max(0.0, remaining())))
            delay = min(2 * delay, backoff[1])
            continue
        if connected:
            listener.counters.reconnects += 1
        connected = True
        delay = backoff[0]
        listener.bus = bus
        listener.bus_failed.clear()
        notifier = can.Notifier(bus, [listener, *also], timeout=0.05)
        listener.announce()
        try:
            next_status = time.monotonic() + status_every
            next_beat = time.monotonic() + heartbeat
            while not stop.is_set() and remaining() > 0 and not listener.bus_failed.is_set():
                listener.bus_failed.wait(min(0.05, max(0.0, remaining())))
                listener.resync_clock()
                now = time.monotonic()
                if now >= next_beat:
                    next_beat += heartbeat
                    listener.announce()
                if on_status is not None and now >= next_status:
                    next_status += status_every
                    on_status(listener.status())
        finally:
            notifier.stop(timeout=1.0)
            listener.bus = None
            if listener.bus_failed.is_set():
                _drain(bus, listener, also=also)
            listener.counters.rx_overflows += int(getattr(bus, "rx_overflows", 0) or 0)
            _shutdown(bus)
        if listener.bus_failed.is_set():
            stop.wait(min(delay, max(0.0, remaining())))
            delay = min(2 * delay, backoff[1])
    listener.finish()
    return listener
