"""``listen --record OUT.mcap``: the live run as MCAP, on the topics of ``analyze``'s overlay.

- ``/joint_states`` — sensor_msgs/msg/JointState: decoded q (rad), q̇ (rad/s), τ (N·m) per cycle;
- ``/ground_truth/tau_ext`` — JointState, effort = τ_d (N·m) when the arm sends truth frames;
- ``/fto/<observer>/tau_ext`` — JointState, effort = τ̂_ext (N·m);
- ``/fto/events`` — collision events (JSON, the overlay's schema), written when each event ends (events
  still on when recording stops are written with ``end`` null);
- ``/fto/listener`` — the listener's other notes (observer resets, joint timeouts), JSON.

Times are the bus clock (ns). Writing happens on a background thread fed through a bounded queue, so the
estimation thread never waits for the disk; a full queue drops records and counts them (``dropped``).
Cycles go to that thread in batches of ``hand_over`` (default :data:`HAND_OVER`): one queue put, one
wake-up of the writer and one hand-over of the GIL per batch instead of per cycle (≈ 5 µs of CPU a cycle
less, 1.25× cheaper recording: ``tools/bench_listener_cpu.py``); an event first hands over the cycles
before it, so the file keeps the order of the calls (byte for byte the file of one-by-one hand-overs).
The file appears under its name only when :meth:`McapRecorder.close` succeeds (the writer is atomic).
"""

from __future__ import annotations

import json
import queue
import threading
from pathlib import Path

import numpy as np

from ..analysis import EVENT_SCHEMA, EVENTS_TOPIC, estimate_topic
from ..logs.mcap_io import GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, McapWriter

#: Topic of the listener's own notes (resets, joint timeouts).
LISTENER_TOPIC = "/fto/listener"
_BATCH = 50  # cycles per write: small, so encoding never holds the listener's GIL for long
#: Cycles handed to the writer thread at once (1: each cycle on its own, the way before).
HAND_OVER = _BATCH


class McapRecorder:
    """Record cycles, estimates and events to ``path`` (see the module docstring); ``t0_ns`` is the bus
    time of t = 0 s; ``params``: observer parameters for the ``fto_observers`` metadata record; ``max_queue``:
    cycles (and events) waiting for the writer beyond which records are dropped; ``hand_over``: cycles per
    hand-over to the writer thread (see the module docstring)."""

    def __init__(self, path: str | Path, joint_names: tuple[str, ...], observers: list[str],
                 params: dict[str, dict[str, object]] | None = None, max_queue: int = 200_000,
                 hand_over: int = HAND_OVER) -> None:
        if hand_over < 1:
            raise ValueError(f"hand_over must be >= 1 cycle, got {hand_over}")
        self.path = Path(path)
        self.joint_names = tuple(joint_names)
        self.observers = list(observers)
        self.t0_ns = 0
        self.dropped = 0
        self.written = 0
        self._writer = McapWriter(self.path)
        if params:
            self._writer.add_metadata("fto_observers", {k: json.dumps(v, sort_keys=True, default=str)
                                                        for k, v in params.items()})
        self.hand_over = hand_over
        self._pending: list[tuple] = []  # type: ignore[type-arg]  # cycles not yet handed over
        self._pending_lock = threading.Lock()  # cycles come from the receive thread, events from any
        self._queue: queue.Queue[tuple[str, object] | None] = queue.Queue(max(1, max_queue // hand_over))
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="fto-mcap-recorder", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ Recorder protocol
    def write_cycle(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                    tau_ext_ref: np.ndarray | None, estimates: dict[str, np.ndarray]) -> None:
        """Queue one cycle (t in s since t0, arrays in the robot's joint order)."""
        cycle = (t, q, qd, tau, tau_ext_ref, {k: np.array(v) for k, v in estimates.items()})
        with self._pending_lock:
            self._pending.append(cycle)
            if len(self._pending) >= self.hand_over:
                self._hand_over()

    def write_event(self, t: float, event: dict[str, object]) -> None:
        """Queue one listener event (detections are written when they end, with their duration)."""
        with self._pending_lock:
            self._hand_over()  # the cycles before it first
            self._put(("event", (t, dict(event))))

    def _hand_over(self) -> None:
        """The pending cycles to the writer as one queue item (the caller holds the lock)."""
        if self._pending:
            batch, self._pending = self._pending, []
            self._put(("cycles", batch), len(batch))

    def close(self) -> None:
        """Finish writing and put the file in place (raises if writing failed)."""
        with self._pending_lock:
            self._hand_over()
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            self._writer.abort()
            raise self._error
        self._writer.close()

    def abort(self) -> None:
        """Stop writing and leave no file (the run failed)."""
        with self._pending_lock:
            self._pending = []
        self._queue.put(None)
        self._thread.join()
        self._writer.abort()

    # ---------------------------------------------------------------- internal
    def _put(self, item: tuple[str, object], records: int = 1) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += records

    def _work(self) -> None:
        cycles: list[tuple] = []  # type: ignore[type-arg]
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    break
                kind, payload = item
                if kind == "cycles":
                    cycles.extend(payload)  # type: ignore[arg-type]
                    while len(cycles) >= _BATCH:
                        self._flush(cycles[:_BATCH])
                        cycles = cycles[_BATCH:]
                else:
                    self._flush(cycles)
                    cycles = []
                    self._event(*payload)  # type: ignore[misc]
            self._flush(cycles)
        except BaseException as exc:  # noqa: BLE001 - reported by close()
            self._error = exc

    def _ns(self, t: np.ndarray | float) -> np.ndarray:
        return self.t0_ns + np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)

    def _flush(self, cycles: list[tuple]) -> None:  # type: ignore[type-arg]
        if not cycles:
            return
        w = self._writer
        t_ns = self._ns(np.array([c[0] for c in cycles]))
        names = self.joint_names
        w.write_joint_states(JOINT_STATES_TOPIC, t_ns, names, np.array([c[1] for c in cycles]),
                             np.array([c[2] for c in cycles]), np.array([c[3] for c in cycles]))
        with_ref = [i for i, c in enumerate(cycles) if c[4] is not None]
        if with_ref:
            w.write_joint_states(GROUND_TRUTH_TOPIC, t_ns[with_ref], names, np.zeros((len(with_ref), 0)), None,
                                 np.array([cycles[i][4] for i in with_ref]))
        empty = np.zeros((len(cycles), 0))
        for name in self.observers:
            w.write_joint_states(estimate_topic(name), t_ns, names, empty, None,
                                 np.array([c[5][name] for c in cycles]))
        self.written += len(cycles)

    def _event(self, t: float, event: dict[str, object]) -> None:
        t_ns = int(self._ns(t))
        if event.get("kind") == "detection":
            if event.get("phase") == "onset":
                return  # written once, when it ends (or as still open when recording stops)
            msg = {"observer": self.observers[0], "joint": event["joint_name"], "joint_index": event["joint"],
                   "level": event["level"], "onset": event["onset"], "end": event["end"],
                   "duration": event["duration"], "peak": event["peak"], "peak_time": event["peak_time"]}
            onset_ns = int(self._ns(float(event["onset"])))  # type: ignore[arg-type]
            self._writer.write_json(EVENTS_TOPIC, onset_ns, msg, schema_name="fto_fmi/CollisionEvent",
                                    json_schema=EVENT_SCHEMA)
        else:
            self._writer.write_json(LISTENER_TOPIC, t_ns, event, schema_name="fto_fmi/ListenerNote")
