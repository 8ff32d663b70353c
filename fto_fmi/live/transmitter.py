"""The simulated arm on a CAN bus: a scenario's measured samples sent as protocol frames in real time.

Each cycle k sends the truth frame(s) (``ARM_TRUTH_A/B``, τ_d at t_k) and then one ``JOINT<k>_FEEDBACK``
frame per joint (measured q, q̇, τ at t_k). Cycle k is due at ``start + k · period`` on a monotonic clock
(absolute deadlines, so sleeping never accumulates drift); a cycle that is late is sent at once and counted
(``late_cycles``), never skipped. With ``loop`` the scenario starts over after its last sample (the arm
"restarts": positions jump back to the start pose).

A full transmit queue (``ENOBUFS`` from the interface's queue, ``EAGAIN`` from the socket's send buffer) is
not a lost frame: the frame is retried every ``retry_pause`` s for up to ``retry_for`` s (counted as
``queue_full`` answers and ``retried_frames``); only then, or on any other send error (e.g. ``ENETDOWN``:
the interface is down), the frame is given up and counted in ``send_errors`` (by errno in
``send_error_kinds``). Frames are stamped with their cycle's due time (the sample's measurement time) on the
wall clock derived from the monotonic clock read for pacing (one clock read per cycle: in a User-Mode Linux
guest every clock read is a system call): a late cycle goes out late but says when it was measured. Where
the stamps reach the receiver (``sim-arm`` asks the python-can-remote bridge and the ``udp_loopback`` bus to
keep them) a listener then estimates on the arm's sample times, however this machine schedules; SocketCAN
stamps on reception. A bus with ``send_many`` (the batched SocketCAN bus, ``udp_loopback``) gets each cycle
in one call.
"""

from __future__ import annotations

import errno
import select
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Protocol

import can
import numpy as np

from ..errors import ParameterError
from ..sim import Scenario
from ..sim.nlink import NLINK_SCENARIOS, NLinkScenario
from ..sim.scenarios import SCENARIOS, get_scenario
from .protocol import feedback_frames, truth_frames
from .socketcan import is_queue_full

#: Default seconds a frame is retried while the transmit queue is full, and the pause between tries.
RETRY_FOR, RETRY_PAUSE = 0.5, 2e-4

#: How the transmitter waits for the next cycle (see :class:`Transmitter`).
WAITS = ("select", "recv")

#: Every scenario sim-arm can play: the planar arm's and the n-DOF ones (e.g. ``panda_collision``).
SCENARIO_NAMES: tuple[str, ...] = (*SCENARIOS, *NLINK_SCENARIOS)


def scenario_for(name: str, rate: float | None = None, duration: float | None = None) -> Scenario | NLinkScenario:
    """Scenario ``name`` sampled at ``rate`` Hz (default its own, 1 kHz) lasting ``duration`` s (default its own)."""
    scenario: Scenario | NLinkScenario
    if name in NLINK_SCENARIOS:
        scenario = NLINK_SCENARIOS[name]()
    else:
        scenario = get_scenario(name)
    if rate is not None:
        if not (np.isfinite(rate) and 1.0 <= rate <= 20000.0):
            raise ParameterError(f"sim-arm: rate must be in 1 … 20000 Hz, got {rate}")
        scenario = replace(scenario, dt=1.0 / rate)
    if duration is not None:
        if not (np.isfinite(duration) and duration > 0):
            raise ParameterError(f"sim-arm: duration must be > 0 s, got {duration}")
        scenario = replace(scenario, duration=duration)
    return scenario


def encode_run(db: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
               tau_d: np.ndarray | None) -> list[list[can.Message]]:
    """Frames of every cycle (truth first, then feedback per joint), stamped with the sample times t (s)."""
    cycles = []
    for k in range(len(t)):
        frames = [] if tau_d is None else truth_frames(db, float(t[k]), tau_d[k])
        frames += feedback_frames(db, float(t[k]), q[k], qd[k], tau[k])
        cycles.append(frames)
    return cycles


def wait_for_frame(bus: can.BusABC, frame_id: int, timeout: float,
                   stop: threading.Event | None = None) -> bool:
    """Receive until a frame with ``frame_id`` arrives (True) or ``timeout`` s pass (False)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        if stop is not None and stop.is_set():
            return False
        msg = bus.recv(min(0.1, left))
        if msg is not None and msg.arbitration_id == frame_id and not msg.is_error_frame:
            return True
    return False


def scenario_frames(db: Any, scenario: Scenario | NLinkScenario, seed: int | None = 0,
                    truth: bool = True) -> list[list[can.Message]]:
    """Simulate ``scenario`` and encode what the arm measured (and τ_d when ``truth``), cycle by cycle."""
    run = scenario.run(seed=seed)
    s = run.samples
    return encode_run(db, s.t, s.q, s.qd, s.tau, run.tau_d if truth else None)


@dataclass
class TransmitStats:
    """What the transmitter did: cycles and frames sent, late cycles (> 1 period behind), worst lateness (s),
    frames given up (send errors, by errno name), full-queue answers and the frames that needed a retry
    (longest retry, s), loops started, frames received from others."""

    cycles: int = 0
    frames: int = 0
    late_cycles: int = 0
    max_lateness: float = 0.0
    send_errors: int = 0
    send_error_kinds: dict[str, int] = field(default_factory=dict)
    queue_full: int = 0       #: ENOBUFS / EAGAIN answers (each followed by a retry or, finally, a give-up)
    retried_frames: int = 0   #: frames that met a full queue at least once
    cut_short: int = 0        #: one-call cycle sends that stopped early: the next frame was refused, errno lost
    max_retry_s: float = 0.0
    loops: int = 0
    received: int = 0   #: frames from others (alarms; estimates where no filter keeps them out) read
    first_frame_at: float | None = None  #: clock reading when the first frame went out (s, monotonic)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready copy."""
        return asdict(self)


class FrameCycles(Protocol):
    """What :class:`Transmitter` sends: cycle i's frame list by index, and how many cycles there are (a list,
    or :class:`~fto_fmi.live.arm_cycles.PlantCycles` / ``RobotCycles`` making each cycle when asked)."""

    def __len__(self) -> int: ...

    def __getitem__(self, i: int, /) -> list[can.Message]: ...


class Transmitter:
    """Send ``cycles`` on ``bus`` every ``period`` s against a monotonic clock.

    ``cycles`` is a sequence of frame lists: pre-encoded (a list) or made when cycle i is asked for
    (:class:`~fto_fmi.live.arm_cycles.PlantCycles`: asked in order, ``cycles[0]`` again on each loop).
    ``on_receive`` gets every frame read from the bus — while waiting for the next cycle, and (so a late arm
    still hears alarms at once) before each cycle that is already due.

    ``wait``: how the arm waits for the next cycle while it drains the bus — ``"select"`` (default): one
    ``select`` on the bus's descriptor until the cycle is due, the bus read only when something arrived (the
    bus's own buffer emptied first), so an idle bus costs one system call a cycle and no Python receive path;
    ``"recv"``: ``bus.recv(time left)`` until due (python-can's receive loop each cycle: ~35 µs of CPU more
    per 1 ms cycle on this machine, ``tools/bench_live.py --compare``). ``"select"`` needs the real clock and a
    bus with a descriptor (``fileno()``); without one it waits the ``"recv"`` way."""

    def __init__(self, bus: can.BusABC, cycles: FrameCycles, period: float, *,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, drain: bool = True,
                 retry_for: float = RETRY_FOR, retry_pause: float = RETRY_PAUSE,
                 on_receive: Callable[[can.Message], None] | None = None, wait: str = "select") -> None:
        if wait not in WAITS:
            raise ParameterError(f"sim-arm: wait must be one of {', '.join(WAITS)}, got {wait!r}")
        if not cycles:
            raise ParameterError("sim-arm: nothing to send (the scenario has no samples)")
        if not (np.isfinite(period) and period > 0):
            raise ParameterError(f"sim-arm: period must be > 0 s, got {period}")
        self.bus = bus
        self.cycles = cycles
        self.period = float(period)
        self.clock = clock
        self.sleep = sleep
        self.drain = drain
        if not (retry_for >= 0 and retry_pause > 0):
            raise ParameterError(f"sim-arm: retry time must be >= 0 s and its pause > 0 s, got {retry_for}, "
                                 f"{retry_pause}")
        self.retry_for = float(retry_for)
        self.retry_pause = float(retry_pause)
        self.stats = TransmitStats()
        self.on_receive = on_receive
        self.last_error: str | None = None
        #: the bus's one-call cycle send (:meth:`BatchedSocketcanBus.send_many`), where it has one
        self._many: Callable[[list[can.Message]], int] | None = getattr(bus, "send_many", None)
        #: the bus's descriptor the idle wait selects on (None: wait in bus.recv)
        self._fd: int | None = None
        if wait == "select" and drain and clock is time.monotonic:
            self._fd = _descriptor(bus)
        #: frames may wait in the bus's own buffer (read since the bus last said it held none): the
        #: descriptor alone does not show them
        self._buffered = True

    def run(self, duration: float | None = None, loop: bool = False,
            stop: threading.Event | None = None) -> TransmitStats:
        """Send until the cycles run out (or, with ``loop``, until ``duration`` s or ``stop`` is set)."""
        st = self.stats
        n_cycles = len(self.cycles)
        limit = None if duration is None else max(1, int(round(duration / self.period)))
        if not loop:
            limit = n_cycles if limit is None else min(limit, n_cycles)
        start = self.clock()
        wall = time.time() - start  # wall clock = monotonic + wall (the stamp of each cycle)
        k = 0
        while limit is None or k < limit:
            if stop is not None and stop.is_set():
                break
            due = start + k * self.period
            now = self.clock()
            wait = due - now
            if wait > 0:
                self._idle(due)
                now = due
            else:
                lateness = -wait
                st.max_lateness = max(st.max_lateness, lateness)
                if lateness > self.period:
                    st.late_cycles += 1
                if self.on_receive is not None:
                    self._poll()
            i = k % n_cycles
            if i == 0:
                st.loops += 1
            stamp = wall + due  # the sample's time, also for a late cycle (see the module docstring)
            frames = self.cycles[i]
            for msg in frames:
                msg.timestamp = stamp
            if self._many is not None:
                self._send_cycle(frames, stop)
            else:
                for msg in frames:
                    self._send(msg, stop)
            if st.first_frame_at is None:
                st.first_frame_at = now
            st.cycles += 1
            k += 1
        return st

    def _send_cycle(self, frames: list[can.Message], stop: threading.Event | None) -> None:
        """A cycle's frames in as few calls as the bus allows; from the first frame the bus refused on,
        frame by frame with :meth:`_send` (retry while the queue is full, else count the loss)."""
        assert self._many is not None
        refused: can.CanError | None = None
        try:
            done = self._many(frames)
        except can.CanError as exc:
            done, refused = 0, exc
        self.stats.frames += done
        if 0 < done < len(frames):  # sendmmsg stopped at a refused frame and lost its errno: counted here
            self.stats.cut_short += 1
        for msg in frames[done:]:
            self._send(msg, stop, refused)
            refused = None

    def _send(self, msg: can.Message, stop: threading.Event | None, refused: can.CanError | None = None) -> None:
        """Send one frame (``refused``: the error its first try already met); retry while the queue is full
        (up to ``retry_for`` s), else count the loss."""
        st = self.stats
        first: float | None = None
        while True:
            try:
                if refused is not None:
                    error, refused = refused, None
                    raise error
                self.bus.send(msg)
            except can.CanError as exc:
                now = self.clock()
                if is_queue_full(exc):
                    st.queue_full += 1
                    if first is None:
                        first = now
                        st.retried_frames += 1
                    if now - first < self.retry_for and not (stop is not None and stop.is_set()):
                        self.sleep(self.retry_pause)
                        continue
                st.send_errors += 1
                code = getattr(exc, "error_code", None)
                kind = errno.errorcode.get(code, str(code)) if isinstance(code, int) else type(exc).__name__
                st.send_error_kinds[kind] = st.send_error_kinds.get(kind, 0) + 1
                self.last_error = str(exc)
                if first is not None:
                    st.max_retry_s = max(st.max_retry_s, now - first)
                return
            st.frames += 1
            if first is not None:
                st.max_retry_s = max(st.max_retry_s, self.clock() - first)
            return

    def _idle(self, due: float) -> None:
        """Wait until ``due`` (monotonic s); with ``drain``, read and discard what others send meanwhile
        (estimates, alarms), so no queue on the bus or a bridge grows while the arm only talks."""
        if not self.drain:
            self.sleep(due - self.clock())
            return
        if self._fd is not None:
            self._idle_select(due, self._fd)
            return
        while (left := due - self.clock()) > 0:
            try:
                msg = self.bus.recv(left)
            except can.CanError:
                self.sleep(max(0.0, due - self.clock()))
                return
            if msg is not None:
                self._received(msg)

    def _idle_select(self, due: float, fd: int) -> None:
        """:meth:`_idle` by ``select`` on the bus's descriptor: the bus is read (without waiting) only when
        the descriptor is readable or frames may still be in the bus's own buffer, until it says it holds
        none; a frame arriving meanwhile wakes the wait at once, as ``recv`` would."""
        clock, bus = self.clock, self.bus
        while (left := due - clock()) > 0:
            if self._buffered:
                try:
                    msg = bus.recv(0.0)
                except can.CanError:
                    self.sleep(max(0.0, due - clock()))
                    return
                if msg is None:
                    self._buffered = False
                else:
                    self._received(msg)
                continue
            try:
                ready = select.select((fd,), (), (), left)[0]
            except (OSError, ValueError):  # the descriptor went away: the bus's own wait tells why
                self._fd = None
                self._buffered = True
                self._idle(due)
                return
            if ready:
                self._buffered = True

    def _received(self, msg: can.Message) -> None:
        self.stats.received += 1
        if self.on_receive is not None:
            self.on_receive(msg)

    def _poll(self, most: int = 64) -> None:
        """Read (without waiting) up to ``most`` frames already received, for ``on_receive``."""
        assert self.on_receive is not None
        for _ in range(most):
            try:
                msg = self.bus.recv(0.0)
            except can.CanError:
                return
            if msg is None:
                self._buffered = False
                return
            self.stats.received += 1
            self.on_receive(msg)


def _descriptor(bus: can.BusABC) -> int | None:
    """The bus's file descriptor for ``select`` (None: it has none, e.g. python-can's ``virtual`` bus)."""
    try:
        fd = bus.fileno()
    except (NotImplementedError, AttributeError, OSError, ValueError):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None
