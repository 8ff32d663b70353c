"""``fto-fmi listen``: live external-torque estimation and collision alarm on a CAN bus.

The status line shows cycles/s, lag behind the bus and the alarms raised; the exit summary lists the events
in time order (onset, end, duration, peak over the event; observer resets between them). With --json the
summary is one JSON object on stdout; with --json or --quiet the start line and the status line go to
stderr (--quiet: no status line, no summary). Warnings end the summary (on stderr with --json or --quiet);
after 3 s without a frame the listener says on stderr where it listens and what to check.

Exit codes: 0 when cycles were estimated, 3 when nothing was (no frame heard, or no frame that completed a
cycle), 2 on an error (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from types import FrameType

from ._bus import add_bus_arguments, bus_config, bus_opener
from ._common import (
    add_result_options,
    add_robot_arguments,
    emit,
    output_file,
    parse_floats,
    parse_observers,
    positive,
)
from .listen_console import (
    SilenceWatch,
    bus_description,
    exit_code,
    silence_hint,
    status_line,
    summary_text,
    warning_lines,
)

#: Seconds between status lines when stdout is not a terminal.
LOG_EVERY = 5.0
#: Largest --max-lag, s (alarms later than this are no alarms; the lag histogram spans 20 × the limit).
MAX_LAG_LIMIT = 10.0


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``listen``."""
    p = sub.add_parser("listen", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_arguments(p)
    p.add_argument("--joint-map", metavar="FILE",
                   help="joint map TOML (default: the simulated arm's; for --robot/--urdf other than planar2, "
                        "robot joint k on JOINT<k>_FEEDBACK of the arm DBC)")
    p.add_argument("--dbc", metavar="FILE", help="DBC (default: the joint map's, else the packaged arm.dbc)")
    add_robot_arguments(p)
    p.add_argument("--observers", "--observer", dest="observer", default="FTO",
                   help="comma-separated observers; the first drives alarms and --send (default FTO)")
    p.add_argument("--backend", choices=("core", "reference"), default="core",
                   help="observer implementation: compiled core (default) or the NumPy reference")
    p.add_argument("--contact", metavar="NM", help="contact threshold(s), N·m (default: from noise)")
    p.add_argument("--collision", metavar="NM", help="collision threshold(s), N·m (default: from noise)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="the arm's nominal cycle rate: cycle times follow this grid instead of the frame "
                        "timestamps (use it when the interface's timestamps jitter, e.g. the remote bridge)")
    p.add_argument("--joint-timeout", type=float, default=0.05, metavar="S",
                   help="alarm when a joint sends nothing for this long, default %(default)s s")
    p.add_argument("--max-lag", type=float, default=0.05, metavar="S",
                   help="lag behind the bus (bus time of the newest frame - time of the sample estimated) above "
                        "which the listener warns and marks its alarms unreliable, at most 10 s, default %(default)s s")
    p.add_argument("--send", action="store_true", help="send estimate and alarm frames back on the bus")
    p.add_argument("--record", metavar="OUT.mcap", help="record joint states, estimates and events as MCAP")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--stop-when-idle", type=float, default=None, metavar="S",
                   help="stop once frames have come and then none for S seconds (every queued frame is "
                        "read first: a listener slower than the arm still estimates every cycle)")
    p.add_argument("--log-frames", metavar="FILE",
                   help="write every frame heard as a python-can log, format by suffix (.asc, .blf, .csv, .db, "
                        ".log, .mf4 with asammdf, .trc, .txt; text formats also .gz), finished atomically")
    p.add_argument("--summary", metavar="FILE", help="write the exit summary as JSON")
    add_result_options(p, "the exit summary (as --summary writes it)")
    p.set_defaults(func=run)


def _import_before_listening(recording: bool) -> None:
    """Modules the receive loop would import on first use while frames arrive (tens of ms each: the listener
    falls behind the bus), imported before the listener announces itself (tests/test_listen_late_imports.py
    finds any other)."""
    import numpy.ma  # noqa: F401 - np.median imports it: the detector's noise thresholds after the lead-in

    if recording:
        import zstandard  # noqa: F401 - the MCAP recorder's chunk compressor, on its first chunk


def run(args: argparse.Namespace) -> int:
    """Open the bus, listen until the duration, Ctrl-C or SIGTERM, print (and write) the summary."""
    from ..atomic import write_text_atomic
    from ..can.joint_map import JointMap  # (not ..logs.joint_map: the logs package imports its readers, ≈ 0.1 s)
    from ..detect import DetectorConfig, Thresholds
    from ..errors import LogError, ParameterError
    from ..live.assembler import CycleAssembler
    from ..live.listener import LiveEstimator
    from ..live.listener import run as listen
    from ..live.protocol import load_dbc
    from ..pipeline import StreamingEstimator, build_observers
    from ..robots.select import robot_from_args

    chosen = None if not args.joints else [j.strip() for j in args.joints.split(",") if j.strip()]
    if args.joint_map:
        jm = JointMap.load(args.joint_map)
        robot = robot_from_args(args.robot, args.urdf, joint_names=chosen or jm.joint_names,
                                params=args.robot_params)
    elif args.urdf or (args.robot and args.robot.strip().lower() != "planar2"):
        # another robot on the arm protocol: joint k of the robot on JOINT<k>_FEEDBACK (what sim-arm sends)
        robot = robot_from_args(args.robot, args.urdf, joint_names=chosen, params=args.robot_params)
        jm = JointMap.mit_arm(robot.joint_names)
    else:
        jm = JointMap.default()
        robot = robot_from_args(args.robot, None, joint_names=chosen or jm.joint_names)
    db = load_dbc(args.dbc) if args.dbc else jm.load_dbc()
    observers = build_observers(parse_observers(args.observer, ("FTO",)), robot.n)
    estimator = StreamingEstimator(robot, observers, backend=args.backend)
    contact, collision = parse_floats(args.contact, "--contact"), parse_floats(args.collision, "--collision")
    config = DetectorConfig()
    if (contact is None) != (collision is None):
        raise ParameterError("give both --contact and --collision thresholds, or neither")
    if contact is not None and collision is not None:
        config = DetectorConfig(thresholds=Thresholds.explicit(robot.n, contact, collision))
    if args.rate is not None and not (args.rate > 0 and args.rate < 1e5):
        raise ParameterError(f"--rate must be in (0, 100000) Hz, got {args.rate}")
    if args.duration is not None and not args.duration > 0:
        raise ParameterError(f"--duration must be > 0 s, got {args.duration}")
    positive(args.joint_timeout, "--joint-timeout")
    if not 0 < args.max_lag <= MAX_LAG_LIMIT:  # the lag histogram's size grows with the limit
        raise ParameterError(f"--max-lag must be in (0, {MAX_LAG_LIMIT:g}] s, got {args.max_lag}")
    positive(args.stop_when_idle, "--stop-when-idle")
    output_file(args.summary, "--summary")
    output_file(args.record, "--record")
    output_file(args.log_frames, "--log-frames")
    if args.log_frames:
        from ..live.frame_log import format_suffixes
        format_suffixes(args.log_frames)  # an unknown suffix is refused before the bus is opened
    open_bus = bus_opener(args)
    first = open_bus()  # a bus that cannot be opened at all is an error, not a reconnect loop
    pending = [first]  # handed to listen() on its first connect
    config_bus = bus_config(args)
    where = bus_description(config_bus.get("interface"), config_bus.get("channel"), first.channel_info)
    recorder = None
    frame_log = None
    finished = False
    # stdout carries the result; with --json/--quiet the start and status lines go to stderr
    console = sys.stderr if (args.json or args.quiet) else sys.stdout
    tty = console.isatty() and not args.quiet
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}  # put back at the end
    try:
        if args.record:
            from ..live.recorder import McapRecorder
            recorder = McapRecorder(args.record, tuple(robot.joint_names), [o.name for o in observers],
                                    {o.name: o.describe() for o in observers})
        if args.log_frames:
            from ..live.frame_log import FrameLog
            frame_log = FrameLog(args.log_frames)
        _import_before_listening(recording=recorder is not None)
        period = None if args.rate is None else 1.0 / args.rate
        listener = LiveEstimator(CycleAssembler(jm, db, period=period), estimator, detector=config,
                                 joint_timeout=args.joint_timeout, send=args.send, recorder=recorder,
                                 max_lag=args.max_lag)
        stop = threading.Event()

        def on_signal(signum: int, frame: FrameType | None) -> None:
            stop.set()

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        print(f"listen: {', '.join(o.name for o in observers)} on {first.channel_info}, joints "
              f"{', '.join(robot.joint_names)}", file=console, flush=True)

        def opener():  # noqa: ANN202 - first call hands over the bus opened above
            return pending.pop() if pending else open_bus()

        last_line = [0.0]
        silence = SilenceWatch()

        def status(st: dict[str, object]) -> None:
            elapsed = float(st["elapsed"])  # type: ignore[arg-type]
            heard_before = silence.check(elapsed, int(st["frames"]))  # type: ignore[call-overload]
            if heard_before is not None:
                print(("\n" if tty else "") + silence_hint(config_bus.get("interface"), where, silence.after,
                                                           heard_before), file=sys.stderr, flush=True)
            if tty:
                print("\r" + status_line(st) + "\033[K", end="", file=console, flush=True)  # K: clear the rest
            elif not args.quiet and elapsed - last_line[0] >= LOG_EVERY:
                last_line[0] = elapsed
                print(status_line(st), file=console, flush=True)  # not a terminal (a log): every LOG_EVERY s

        listen(opener, listener, duration=args.duration, stop=stop, on_status=status, idle=args.stop_when_idle,
               also=() if frame_log is None else (frame_log.write,))
        finished = True
    finally:  # on any error: no leaked bus, no half-written recording or frame log
        for sig, handler in handlers.items():
            if handler is not None:  # None: not installed from Python, nothing to put back
                signal.signal(sig, handler)
        if pending:
            pending.pop().shutdown()
        if recorder is not None:
            if finished:
                recorder.close()
            else:
                recorder.abort()
        if frame_log is not None and not finished:
            frame_log.abort()
    if tty:
        print(file=console)
    log_error = None
    if frame_log is not None:
        try:
            frame_log.close()
        except LogError as exc:  # the writer failed (its file removed): summary first, then the error line
            log_error = exc
    summary = listener.summary()
    summary["bus"] = where
    if recorder is not None:
        summary["record"] = {"path": args.record, "cycles": recorder.written, "dropped": recorder.dropped}
    if frame_log is not None:
        summary["frame_log"] = frame_log.describe()
    code = exit_code(summary)
    summary["exit_code"] = code
    text = json.dumps(summary, indent=2, default=str) + "\n"
    if args.summary:
        write_text_atomic(args.summary, text)
    emit(args, summary_text(summary, where), json.loads(text))
    if args.json or args.quiet:  # no text summary on stdout to end with the warnings: they go to stderr
        for line in warning_lines(summary, where):
            print(line, file=sys.stderr, flush=True)
    if log_error is not None:
        raise log_error
    return code


#: The names the summary and status text had here (kept for callers).
_summary_text = summary_text
_status_line = status_line
