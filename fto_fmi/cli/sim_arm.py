"""``fto-fmi sim-arm``: the simulated arm as its own process, sending protocol frames in real time.

The 2-link scenarios run on the C plant as the clock runs: each cycle is computed when it is due and sent
at once (the first frame leaves as soon as the bus is open, for any ``--duration`` or ``--loop``), and the
arm listens: with ``--reflex stop|retract`` the listener's alarm frame (``listen --send``) makes it hold its
pose or back off along its path from the next cycle on. The n-DOF scenarios (``panda_collision``) step
their C plant the same way (no reflex). With ``--fd`` (a CAN FD bus) the frames go out
as CAN FD frames: the same 8-byte payloads, bit-rate switch set.

The transmit summary (frames, cycles, late cycles, full-queue retries, send errors, reflexes) is printed at
the end; --json prints it as one JSON object on stdout (the start lines go to stderr), --quiet prints only
warnings (on stderr). Exit code 1 when frames were given up (send errors), 2 on an error.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from types import FrameType
from typing import TYPE_CHECKING

from ._bus import add_bus_arguments, bus_opener
from ._common import add_result_options, emit, output_file, positive

if TYPE_CHECKING:
    from can.typechecking import CanFilter

    from ..live.transmitter import FrameCycles


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``sim-arm``."""
    p = sub.add_parser("sim-arm", description=__doc__)
    add_bus_arguments(p)
    from ..live.transmitter import SCENARIO_NAMES

    p.add_argument("--scenario", choices=SCENARIO_NAMES, default="collision",
                   help="simulated study to play, default %(default)s")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="cycle rate (the scenario is simulated at this sample rate), default 1000")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds to run (without --loop: the scenario is simulated this long, holding the "
                        "end pose); default the scenario's own (4 s), or forever with --loop")
    p.add_argument("--loop", action="store_true", help="start the scenario over after its end (arm restart)")
    p.add_argument("--seed", type=int, default=0, help="noise seed, default 0")
    p.add_argument("--no-truth", action="store_true", help="do not send the ground-truth frames")
    p.add_argument("--wait-for-listener", type=float, default=None, metavar="S",
                   help="start sending only once a listener announced itself (its FTO_ALARM frame, sent by "
                        "'listen --send' on connect); give up after S seconds")
    p.add_argument("--queue-retry", type=float, default=None, metavar="S",
                   help="retry a frame this long while the transmit queue is full (ENOBUFS), default 0.5 s")
    from ..live.arm_cycles import REFLEX_CHOICES, REFLEX_TRIGGERS

    p.add_argument("--reflex", choices=REFLEX_CHOICES, default="none",
                   help="what the arm does on the listener's alarm frame: stop (hold the current pose), "
                        "retract (move back along the path from the current pose) or none; default "
                        "%(default)s (2-link scenarios)")
    p.add_argument("--reflex-on", choices=REFLEX_TRIGGERS, default="collision",
                   help="alarm state (or above) that starts the reflex, default %(default)s")
    from ..live.transmitter import WAITS

    # how the arm waits between cycles (the old way, "recv", kept for tools/bench_live.py --compare)
    p.add_argument("--idle-wait", choices=WAITS, default="select", help=argparse.SUPPRESS)
    p.add_argument("--dbc", metavar="FILE", help="DBC of the protocol (default: the packaged arm.dbc)")
    p.add_argument("--summary", metavar="FILE", help="write the transmit counts as JSON")
    add_result_options(p, "the transmit counts (as --summary writes them)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Open the bus, send each cycle as it is computed (the C plant stepped), paced against a
    monotonic clock, react to alarms, report the counts."""
    t_entry = time.monotonic()
    from ..atomic import write_text_atomic
    from ..errors import BusError, ParameterError
    from ..live.arm_cycles import PlantCycles, RobotCycles
    from ..live.protocol import load_dbc
    from ..live.transmitter import RETRY_FOR, Transmitter, scenario_for, wait_for_frame
    from ..sim import Scenario

    if args.seed < 0:
        raise ParameterError(f"--seed must be >= 0, got {args.seed}")
    positive(args.wait_for_listener, "--wait-for-listener")
    if args.queue_retry is not None and not 0 <= args.queue_retry < 3600:
        raise ParameterError(f"--queue-retry must be in 0 … 3600 s, got {args.queue_retry}")
    output_file(args.summary, "--summary")
    stop = threading.Event()
    console = sys.stderr if (args.json or args.quiet) else sys.stdout  # stdout carries the result

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    db = load_dbc(args.dbc)
    scenario = scenario_for(args.scenario, args.rate, None if args.loop else args.duration)
    realtime = True  # every scenario steps its C plant as the clock runs (n-DOF ones without a reflex)
    if not isinstance(scenario, Scenario) and args.reflex != "none":
        raise ParameterError(f"--reflex {args.reflex}: scenario {args.scenario} has no reflex (n-DOF plant); "
                             "the reflex needs a 2-link scenario (paper, collision, contact)")
    if getattr(args, "interface", None) in ("remote", "udp_loopback"):
        # the loopback bridge's virtual bus (and the udp_loopback bus) keep the arm's stamps (each cycle's sample
        # time): a stall of this machine then delays frames but does not bend the time a listener estimates on
        args.bus_kwargs = {**(getattr(args, "bus_kwargs", None) or {}), "preserve_timestamps": True}
    alarm_id = db.get_message_by_name("FTO_ALARM").frame_id
    # the arm reads only the listener's alarm frames (a SocketCAN bus filters in the kernel: estimates
    # sent back at the cycle rate cost the arm nothing)
    only_alarms: list[CanFilter] = [{"can_id": alarm_id, "can_mask": 0x7FF, "extended": False}]
    if getattr(args, "interface", None) == "remote":
        # python-can-remote's server opens its bus with the client's config: with the filter in it, the bridge
        # filters too and never relays the estimates (1 frame a cycle) to the arm, which would only drop them
        args.bus_kwargs = {**(getattr(args, "bus_kwargs", None) or {}), "can_filters": only_alarms}
    bus = bus_opener(args)()  # opened first: a listener's announcement during the simulation is kept
    try:
        bus.set_filters(only_alarms)
        fd = bool(getattr(args, "fd", False))  # a CAN FD bus: the same 8-byte payloads, bit-rate switch
        plant: PlantCycles | None = None
        cycles: FrameCycles
        if isinstance(scenario, Scenario):
            cycles = plant = PlantCycles(db, scenario, args.seed, truth=not args.no_truth, reflex=args.reflex,
                                         reflex_on=args.reflex_on, fd=fd)
        else:
            cycles = RobotCycles(db, scenario, args.seed, truth=not args.no_truth, fd=fd)
        waited = time.monotonic()
        if args.wait_for_listener is not None:
            if not wait_for_frame(bus, alarm_id, args.wait_for_listener, stop):
                raise BusError(f"no listener announced itself within {args.wait_for_listener} s on "
                               f"{bus.channel_info}; start 'fto-fmi listen --send' on the same bus")
        waited = time.monotonic() - waited
    except BaseException:
        bus.shutdown()
        raise
    per_cycle = len(scenario.q_start) + (0 if args.no_truth else (len(scenario.q_start) + 3) // 4)
    print(f"sim-arm: {args.scenario}, {len(cycles)} cycles of {per_cycle} frames at "
          f"{1 / scenario.dt:g} Hz on {bus.channel_info}{' (looping)' if args.loop else ''}"
          f"{'' if realtime else ' (pre-simulated)'}"
          f"{f', reflex {args.reflex} on {args.reflex_on}' if args.reflex != 'none' else ''}", file=console,
          flush=True)
    t0 = time.monotonic()
    try:
        retry = RETRY_FOR if args.queue_retry is None else args.queue_retry
        stats = Transmitter(bus, cycles, scenario.dt, retry_for=retry,
                            on_receive=None if plant is None else plant.on_frame, wait=args.idle_wait).run(
            args.duration if args.loop else None, args.loop, stop)
    finally:
        bus.shutdown()
    elapsed = time.monotonic() - t0
    out = stats.as_dict() | {"elapsed_s": elapsed, "scenario": args.scenario, "rate_hz": 1 / scenario.dt,
                             "mode": "realtime" if realtime else "pre-simulated",
                             # from the command's start to its first frame, the wait for a listener excluded
                             "first_frame_s": (None if stats.first_frame_at is None
                                               else stats.first_frame_at - t_entry - waited),
                             "reflex": args.reflex, "reflex_on": args.reflex_on,
                             "alarms": 0 if plant is None else plant.alarms,
                             "reflexes": 0 if plant is None else len(plant.reflexes),
                             "ignored_alarms": 0 if plant is None else plant.ignored_alarms,
                             "reflex_events": [] if plant is None else [r.as_dict() for r in plant.reflexes]}
    text = (f"sim-arm: sent {stats.frames} frames in {stats.cycles} cycles over {elapsed:.2f} s; "
            f"late cycles {stats.late_cycles} (worst {stats.max_lateness * 1e3:.2f} ms), "
            f"full transmit queue {stats.queue_full + stats.cut_short} times ({stats.retried_frames} frames "
            f"retried, longest {stats.max_retry_s * 1e3:.1f} ms), send errors {stats.send_errors}"
            + (f"; reflexes {out['reflexes']} ({out['alarms']} alarm frames read)" if plant is not None else "")
            + (f" ({', '.join(f'{k} {v}' for k, v in sorted(stats.send_error_kinds.items()))})"
               if stats.send_error_kinds else ""))
    if args.summary:
        write_text_atomic(args.summary, json.dumps(out, indent=2) + "\n")
    emit(args, text, out)
    if stats.send_errors and (args.json or args.quiet):  # the text summary says it; else a warning on stderr
        print(f"sim-arm: WARNING: {stats.send_errors} frames given up (send errors)", file=sys.stderr, flush=True)
    return 0 if stats.send_errors == 0 else 1
