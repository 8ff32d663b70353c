"""The simulated 2-link arm computed as its cycles are sent, and its reflex to the listener's alarm.

:class:`PlantCycles` is what :class:`~fto_fmi.live.transmitter.Transmitter` sends for a 2-link scenario:
cycle k is made when it is due — the C plant (:class:`~fto_fmi.sim.c_plant.CPlant`) advances one sample,
its measured q, q̇, τ and true τ_d are encoded — so the first frame leaves at once for any duration, and the
arm can react to what it hears. Cycles are asked for in order (0, 1, 2 …; 0 again starts the scenario
over: ``--loop``). The record equals ``scenario.run(seed)`` sample for sample.

The reflex: every frame the arm receives goes to :meth:`PlantCycles.on_frame`; an ``FTO_ALARM`` frame whose
state is at least ``reflex_on`` (``contact`` < ``collision``) starts the chosen reflex (``stop``: hold the
measured pose; ``retract``: from the path's point nearest the measured pose, run the path backwards to the
start pose) from the next cycle the arm computes.
Each reflex is noted (:class:`Reflex`): the alarm (its counter, state, bus timestamp), the number of cycles
sent when it was read, and the sample that was the first under the reflex — so the reaction is measured in
the arm's cycles (1 cycle = 1 sample period of arm time), not in how fast this machine schedules processes.
One reflex per run; a new loop starts without one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import can

from ..can.arm import feedback_message_name
from ..errors import ParameterError
from ..sim.c_plant import REFLEXES, CPlant
from ..sim.scenarios import Scenario
from .fast_frames import GroupedEncoder, message_codec
from .messages import new_message
from .protocol import ALARM_STATES, decode_alarm

#: ``--reflex`` choices: none, or a reflex of the C plant.
REFLEX_CHOICES: tuple[str, ...] = ("none", *REFLEXES)
#: ``--reflex-on`` choices: the alarm states that can start the reflex (and every state above them).
REFLEX_TRIGGERS: tuple[str, ...] = ("contact", "collision")
#: Most cycles of an n-DOF run whose frames are kept for the next passes (20 s at 1 kHz; ~9 frames a cycle).
KEEP_CYCLES = 20_000


@dataclass
class Reflex:
    """One reflex: the alarm that started it and when it took effect (arm samples, bus and arm times, s)."""

    kind: str                 #: stop | retract
    alarm_state: str          #: the alarm's state (contact, collision)
    alarm_counter: int        #: its rolling counter
    alarm_stamp: float        #: its timestamp as received (s; the bus's or the sender's clock)
    cycles_sent: int          #: cycles the arm had sent when it read the alarm
    loop: int                 #: which pass of the scenario (1-based)
    sample: int               #: first sample computed under the reflex (within the pass)
    sample_t: float           #: its sample time, s
    reaction_cycles: int      #: cycles from reading the alarm to the first reacting one (1: the next)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready copy."""
        return asdict(self)


class _CycleEncoder:
    """The frames :func:`~fto_fmi.live.protocol.truth_frames` + :func:`~fto_fmi.live.protocol.feedback_frames`
    make, byte for byte (values clamped to each signal's range the same way), with the messages, ranges and
    constant signals (motor id, temperature, error code, unused truth slots) worked out once
    (:mod:`fto_fmi.live.fast_frames`), so a cycle is encoded in real time."""

    def __init__(self, db: Any, n: int, truth: bool) -> None:
        self.feedback = [db.get_message_by_name(feedback_message_name(j)) for j in range(n)]
        self._truth = GroupedEncoder(db, ("ARM_TRUTH_A", "ARM_TRUTH_B"), "tau_d", n) if truth else None
        self.truth = [] if self._truth is None else self._truth.messages
        self.n = n
        self._feedback = [message_codec(msg, ("position", "velocity", "torque"),
                                        {"motor_id": float(j + 1), "temperature": 30.0, "error": 0.0})
                          for j, msg in enumerate(self.feedback)]

    def frames(self, t: float, q: Any, qd: Any, tau: Any, tau_d: Any) -> list[can.Message]:
        """The cycle's frames (truth first, then feedback per joint), stamped ``t`` (s); q, q̇, τ, τ_d: [n]."""
        t = float(t)
        out = [] if self._truth is None else self._truth.frames(t, tau_d)
        q, qd, tau = (x.tolist() if hasattr(x, "tolist") else [float(v) for v in x] for x in (q, qd, tau))
        for (frame_id, extended, dlc, pack), row in zip(self._feedback, zip(q, qd, tau, strict=True), strict=True):
            out.append(new_message(t, frame_id, extended, False, False, None, dlc, bytearray(pack(row)),
                                   False, True, False, False))
        return out


class PlantCycles:
    """Cycles of a 2-link ``scenario`` made on demand from the C plant (noise ``seed``), with ``truth``
    frames (τ_d) first; ``reflex`` (none, stop, retract) on alarms of state ``reflex_on`` or above; ``fd``
    marks every frame CAN FD (bit-rate switch)."""

    def __init__(self, db: Any, scenario: Scenario, seed: int | None = 0, *, truth: bool = True,
                 reflex: str = "none", reflex_on: str = "collision", fd: bool = False) -> None:
        if reflex not in REFLEX_CHOICES:
            raise ParameterError(f"sim-arm: --reflex must be one of {', '.join(REFLEX_CHOICES)}, got {reflex!r}")
        if reflex_on not in REFLEX_TRIGGERS:
            raise ParameterError(f"sim-arm: --reflex-on must be one of {', '.join(REFLEX_TRIGGERS)}, "
                                 f"got {reflex_on!r}")
        self.db = db
        self.scenario = scenario
        self.seed = seed
        self.truth = truth
        self.reflex = reflex
        self.reflex_level = ALARM_STATES[reflex_on]
        self.fd = fd
        self.n = int(round(scenario.duration / scenario.dt)) + 1
        if self.n < 1:
            raise ParameterError("sim-arm: nothing to send (the scenario has no samples)")
        self._alarm_id = db.get_message_by_name("FTO_ALARM").frame_id
        self._encoder = _CycleEncoder(db, len(scenario.q_start), truth)
        self._plant: CPlant | None = None
        self._primed: CPlant | None = CPlant(scenario, seed)  # cycle 0 costs no more than the others
        self._next = 0
        self._sent = 0            # cycles made so far (all passes)
        self.loops = 0
        self.reflexes: list[Reflex] = []
        self.alarms = 0           # alarm frames read
        self.ignored_alarms = 0   # alarms at or above the trigger that came while a reflex was active

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> list[can.Message]:
        """The frames of cycle ``i`` (in order; 0 starts the scenario over), stamped with its sample time."""
        if i == 0:
            self._plant, self._primed = self._primed or CPlant(self.scenario, self.seed), None
            self.loops += 1
        elif self._plant is None or i != self._next:
            raise ParameterError(f"sim-arm: cycle {i} asked for out of order (next is {self._next})")
        else:
            self._plant.advance()
        self._next = i + 1
        self._sent += 1
        out = self._plant.out
        frames = self._encoder.frames(out.t, out.q_m, out.qd_m, out.tau_m, out.tau_d)
        if self.fd:
            for frame in frames:
                frame.is_fd = True
                frame.bitrate_switch = True
        if self.reflexes and self.reflexes[-1].loop == self.loops and self.reflexes[-1].sample == i:
            self.reflexes[-1].reaction_cycles = self._sent - self.reflexes[-1].cycles_sent
        return frames

    def on_frame(self, msg: can.Message) -> None:
        """A frame the arm received: an alarm at or above the trigger starts the reflex (if none is on)."""
        if msg.arbitration_id != self._alarm_id or msg.is_error_frame:
            return
        self.alarms += 1
        try:
            alarm = decode_alarm(self.db, msg)
        except Exception:  # a malformed alarm is not a reason to stop the arm  # noqa: BLE001
            return
        level = ALARM_STATES.get(str(alarm["state"]), -1)
        if self.reflex == "none" or self._plant is None or not self.reflex_level <= level <= ALARM_STATES["collision"]:
            return
        if self._plant.reflex_kind is not None:
            self.ignored_alarms += 1
            return
        sample = self._plant.reflex(self.reflex)
        counter = alarm["counter"]
        self.reflexes.append(Reflex(self.reflex, str(alarm["state"]), int(counter) if isinstance(counter, int) else -1,
                                    float(msg.timestamp), self._sent, self.loops, sample,
                                    sample * self.scenario.dt, 0))


class RobotCycles:
    """Cycles of an n-DOF ``scenario`` (:class:`~fto_fmi.sim.nlink.NLinkScenario`, e.g. ``panda_collision``)
    made on demand from its C plant stepped one sample at a time (noise ``seed``), ``truth`` frames first: the
    first frame leaves at once for any duration, and the record equals ``scenario.run(seed)`` sample for
    sample. Asked in order (0 starts the scenario over); ``fd`` marks every frame CAN FD. No reflex, so every
    pass is the same record: a run of at most :data:`KEEP_CYCLES` cycles keeps its first pass's frames and
    sends them again on the next passes (``--loop``) instead of computing them anew."""

    def __init__(self, db: Any, scenario: Any, seed: int | None = 0, *, truth: bool = True,
                 fd: bool = False) -> None:
        self.scenario = scenario
        self.seed = seed
        self.fd = fd
        self.n = int(round(scenario.duration / scenario.dt)) + 1
        self.joints = len(scenario.q_start)
        self._encoder = _CycleEncoder(db, self.joints, truth)
        self._primed: Any = scenario.stepped(seed)  # set up before the clock starts: cycle 0 costs no more
        self._plant: Any = None
        self._next = 0
        self.loops = 0
        self._kept: list[list[can.Message]] | None = [] if self.n <= KEEP_CYCLES else None

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> list[can.Message]:
        """The frames of cycle ``i`` (in order; 0 starts the scenario over), stamped with its sample time."""
        if i == 0:
            self.loops += 1
        elif i != self._next:
            raise ParameterError(f"sim-arm: cycle {i} asked for out of order (next is {self._next})")
        self._next = i + 1
        kept = self._kept
        if kept is not None and len(kept) == self.n:  # a later pass: the first pass's frames again
            return kept[i]
        if i == 0:
            self._plant, self._primed = self._primed or self.scenario.stepped(self.seed), None
        else:
            self._plant.advance()
        n, row = self.joints, self._plant.row
        frames = self._encoder.frames(float(row[0]), row[1:1 + n], row[1 + n:1 + 2 * n], row[1 + 2 * n:1 + 3 * n],
                                      row[1 + 3 * n:1 + 4 * n])
        if self.fd:
            for frame in frames:
                frame.is_fd = True
                frame.bitrate_switch = True
        if kept is not None:
            kept.append(frames)
        return frames
