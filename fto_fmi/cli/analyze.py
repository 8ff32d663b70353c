"""``fto-fmi analyze``: external-torque estimates, collision events, metrics and plots for recorded logs.

Writes ``OUT/<log>/`` (estimates.csv and .parquet, events.csv, summary.json, one PNG per joint,
overlay.mcap) and ``OUT/summary.json`` for all logs; prints a table of RMSE (reference known) and
detection delays per observer and joint.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..errors import FtoError, ParameterError
from ..plots import FORMATS
from ._common import (
    add_log_arguments,
    add_result_options,
    add_robot_arguments,
    emit,
    format_table,
    not_stdout,
    parse_floats,
    parse_names,
    parse_observers,
    parse_params,
    progress_bar,
)
from .analyze_progress import NullBar, StageBar

if TYPE_CHECKING:
    from ..analysis import AnalyzeOptions, BatchSummary, LogSummary
    from ..analysis.store import OutputRoot
    from ..analysis.summary import LevelScore
    from ..detect import DetectorConfig


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``analyze``."""
    p = sub.add_parser("analyze", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="MCAP, rosbag2 folder or .db3, CAN log (.log/.asc/.blf/.trc) or CSV/Parquet: paths, "
                        "globs or fsspec URLs (s3://bucket/robot-*/*.mcap, gs://..., file://...)")
    p.add_argument("-o", "--out", default="out/analyze", metavar="DIR",
                   help="output folder or fsspec URL (created if missing; default out/analyze)")
    p.add_argument("--observers", "--observer", dest="observer", metavar="LIST",
                   help="comma-separated observers (default fto,eso,gmo; "
                        "also ndob, sta, fto_reduced, fto_basic)")
    p.add_argument("--param", action="append", metavar="OBS.NAME=V",
                   help="an observer parameter, repeatable: FTO.alpha=0.8, GMO.K=50,80 (one value or one "
                        "per joint; default: the paper's gains); FTO.scheme=implicit for the implicit step")
    p.add_argument("--params-file", metavar="TOML",
                   help="observer parameters from a TOML file (as `fto-fmi tune` writes: [FTO] K1 = ...); "
                        "tables of observers not run are ignored, --param overrides it")
    add_robot_arguments(p)
    add_log_arguments(p)
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="CAN logs: the arm's nominal cycle rate; sample times follow its grid instead of the "
                        "frame timestamps, as `listen --rate` does live (so a capture analyses as it was heard)")
    p.add_argument("--start", type=float, metavar="S", help="analyse from this time on (s, the log's t)")
    p.add_argument("--end", type=float, metavar="S", help="analyse up to this time (s)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="logs analysed in parallel (processes)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="send one task per log to this running Dask cluster (dask[distributed] needed; its "
                        "workers must reach the logs and --out, e.g. object storage or a shared folder)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="start a local Dask cluster of N worker processes for the logs")
    p.add_argument("--resume", action="store_true",
                   help="skip logs whose outputs are complete and were made from the same input (size and "
                        "checksum) with the same options")
    p.add_argument("--backend", choices=("core", "reference"),
                   help="observer implementation (default: the compiled core when installed)")
    det = p.add_argument_group("collision detection (thresholds on |τ̂_ext|, N·m)")
    det.add_argument("--contact", metavar="NM", help="contact threshold(s): one value or one per joint "
                                                      "(default: from the noise on the lead-in)")
    det.add_argument("--collision", metavar="NM", help="collision threshold(s): one value or one per joint")
    det.add_argument("--hysteresis", type=float, default=0.5, metavar="F",
                     help="leave a level below F x its threshold (default 0.5)")
    det.add_argument("--lead-in", type=float, default=0.5, metavar="S",
                     help="quiet lead-in (s) whose noise sets the default thresholds (default 0.5)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures (per joint and the overview)")
    p.add_argument("--plot-format", choices=FORMATS, default="png",
                   help="file format of the figures (default %(default)s)")
    p.add_argument("--no-report", action="store_true",
                   help="skip report.html (per log) and index.html (the run)")
    p.add_argument("--no-overlay", action="store_true", help="skip overlay.mcap (input + estimates + events)")
    big = p.add_argument_group("long logs (analysis in chunks, memory bounded by the chunk)")
    big.add_argument("--chunked", choices=("auto", "always", "never"), default="auto",
                     help="analyse an MCAP file chunk by chunk: 'auto' (default) from 1 GiB on (~10^7 samples), "
                          "'always', or 'never'; same estimates, events and scores as in memory, no figures")
    big.add_argument("--no-csv", action="store_true",
                     help="skip estimates.csv (estimates.parquet only: 10^8 samples are ~15 GB of CSV text)")
    big.add_argument("--in-memory", action="store_true", help="the whole log in memory (= --chunked never)")
    big.add_argument("--chunk-rows", type=int, default=1 << 16, metavar="N",
                     help="samples per chunk of the chunked analysis (default %(default)s)")
    add_result_options(p, "the combined summary (as OUT/summary.json has it, with the output folder)")
    p.set_defaults(func=run)


def _detection(args: argparse.Namespace) -> DetectorConfig:
    from ..detect import DetectorConfig, Thresholds

    contact = parse_floats(args.contact, "--contact")
    collision = parse_floats(args.collision, "--collision")
    if (contact is None) != (collision is None):
        raise ParameterError("give both --contact and --collision thresholds, or neither (then they come "
                             "from the noise on the lead-in)")
    thresholds = None
    if contact is not None and collision is not None:
        n = max(len(contact), len(collision))
        thresholds = Thresholds.explicit(n, contact if len(contact) > 1 else contact[0],
                                         collision if len(collision) > 1 else collision[0], args.hysteresis)
    skip = min(DetectorConfig.skip, args.lead_in / 2)
    return DetectorConfig(thresholds=thresholds, hysteresis=args.hysteresis, lead_in=args.lead_in, skip=skip)


def observer_params(args: argparse.Namespace, observers: Sequence[str]) -> dict[str, dict[str, object]]:
    """The parameters of the observers run: ``--params-file`` (its tables of these observers), then
    ``--param`` over it."""
    from ..params_file import merge_params, read_params_file

    from_file = read_params_file(args.params_file) if getattr(args, "params_file", None) else {}
    return merge_params({k: v for k, v in from_file.items() if k in observers}, parse_params(args.param, observers))


def options_from_args(args: argparse.Namespace) -> AnalyzeOptions:
    """The :class:`~fto_fmi.analysis.AnalyzeOptions` of the command line."""
    from ..analysis import AnalyzeOptions
    from ..logs.gaps import check_max_gap

    for option, value in (("--start", args.start), ("--end", args.end)):
        if value is not None and not math.isfinite(value):
            raise ParameterError(f"{option} must be a finite time in s, got {value}")
    if args.rate is not None and not (math.isfinite(args.rate) and 0 < args.rate < 1e5):
        raise ParameterError(f"--rate must be in (0, 100000) Hz, got {args.rate}")
    if args.start is not None and args.end is not None and args.end <= args.start:
        raise ParameterError(f"--end {args.end} s must be after --start {args.start} s")
    observers = parse_observers(args.observer)
    return AnalyzeOptions(
        observers=observers, params=observer_params(args, observers), robot=args.robot, urdf=args.urdf,
        robot_params=args.robot_params, joints=parse_names(args.joints, "--joints"),
        allow_truncated=args.allow_truncated, clock=args.clock, max_gap=check_max_gap(args.max_gap),
        joint_map=args.joint_map, dbc=args.dbc, rate=args.rate, topic=args.topic, start=args.start, end=args.end,
        backend=args.backend, detection=_detection(args),
        plots=not args.no_plots, overlay=not args.no_overlay, plot_format=args.plot_format,
        report=not args.no_report, csv=not args.no_csv, chunked="never" if args.in_memory else args.chunked,
        chunk_rows=_chunk_rows(args.chunk_rows),
    )


def _chunk_rows(rows: int) -> int:
    if rows < 100:
        raise ParameterError(f"--chunk-rows must be >= 100 samples, got {rows}")
    return rows


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{1e3 * x:.1f} ms"


#: Widest printed table (characters) before it turns to one row per joint and observer.
WIDE_LIMIT = 120


def _delay_cell(d: LevelScore | None) -> str:
    """Mean delay of a level's detections, with misses and false alarms when there are any."""
    if d is None or not d.episodes:
        return "-"
    text = "missed" if d.mean_delay is None else _ms(d.mean_delay)
    extras = []
    if d.missed and d.mean_delay is not None:
        extras.append(f"{d.missed} missed")
    if d.false_alarms:
        extras.append(f"{d.false_alarms} false")
    return text + (f" ({', '.join(extras)})" if extras else "")


def format_log_table(summary: LogSummary) -> str:
    """The printed table of one log: per observer and joint the RMSE (N·m) and the mean detection delay of
    the contact and collision levels (reference known), else the number of events per level."""
    joints = summary.joints
    has_ref = summary.reference
    rate = summary.rate_hz
    lines = [f"{summary.name}: {summary.samples} samples, {summary.duration:.3f} s"
             + (f" at {rate:.0f} Hz" if rate else "") + f", joints {', '.join(joints)}; "
             + ("reference torque: yes" if has_ref else "no reference torque (no RMSE, no delays)")]
    if summary.robot.model:
        lines[0] += f"; robot model: {summary.robot.model}"

    sub = ["RMSE [N·m]", "contact delay", "collision delay"] if has_ref else ["contact events",
                                                                              "collision events"]
    observers = summary.observers

    def cells(name: str, jn: str) -> list[str]:
        entry = observers[name].joints[jn]
        if has_ref:
            det = entry.detection or {}
            rmse = "-" if entry.rmse is None else f"{entry.rmse:.4f}"
            return [rmse, _delay_cell(det.get("contact")), _delay_cell(det.get("collision"))]
        return [str(entry.events.get("contact", 0)), str(entry.events.get("collision", 0))]

    # wide (a column group per joint) while it fits a terminal, else one row per joint and observer
    groups = [("", 1)] + [(jn, len(sub)) for jn in joints]
    wide = [["observer"] + sub * len(joints)]
    wide += [[name] + [c for jn in joints for c in cells(name, jn)] for name in observers]
    table = format_table(wide, groups)
    if max(len(line) for line in table) > WIDE_LIMIT or len(table[0]) > len(table[1]):  # or a name overflows
        long = [["joint", "observer", *sub]]
        for jn in joints:
            long += [[jn if k == 0 else "", name, *cells(name, jn)] for k, name in enumerate(observers)]
        table = format_table(long)
    lines += table
    warnings = summary.warnings()
    for w in warnings[:5]:
        lines.append(f"  warning: {w}")
    if len(warnings) > 5:
        lines.append(f"  ... {len(warnings) - 5} more warnings in summary.json")
    return "\n".join(lines)


def _result_text(combined: BatchSummary, out: OutputRoot, logs: int, elapsed: float) -> str:
    """What ``analyze`` prints: each log's table and outputs, then the batch line."""
    lines: list[str] = []
    for summary in combined.logs:
        lines.append(format_log_table(summary))
        folder = out.display(summary.name)
        figures = [f for f in summary.outputs if f.rsplit(".", 1)[-1] in FORMATS]
        others = [f for f in summary.outputs if f not in figures]
        lines.append(f"  outputs: {folder}/ ({', '.join(others)})")
        if 0 < len(figures) <= 3:
            lines.append(f"  plots:   {', '.join(f'{folder}/{p}' for p in figures)}")
        elif figures:
            lines.append(f"  plots:   {folder}/ ({', '.join(figures)})")
        lines.append("")
    resumed = f" ({len(combined.resumed)} complete from an earlier run, not redone)" if combined.resumed else ""
    lines.append(f"analysed {len(combined.logs)} of {logs} log(s) in {elapsed:.1f} s{resumed}; "
                 f"combined summary: {out.display('summary.json')}")
    if combined.fleet_outputs:
        lines.append(f"fleet: {', '.join(out.display(f) for f in combined.fleet_outputs)}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Analyse every log; print the tables and where the outputs went; non-zero exit if any failed."""
    from ..analysis import LogOutcome, analyze_logs
    from ..analysis.memory import return_freed_memory
    from ..analysis.store import OutputRoot, expand_inputs
    from ..analysis.summary import to_json_data

    not_stdout(args.out)
    return_freed_memory()  # a long log's freed arrays leave the process (RSS stays near what is held)
    paths = expand_inputs(args.logs)
    out = OutputRoot(args.out)
    out.prepare()
    options = options_from_args(args)
    show = sys.stdout.isatty() and not (args.json or args.quiet)  # progress: a terminal, not --json/--quiet
    started = time.perf_counter()
    here = args.scheduler is None and args.workers is None and (args.jobs == 1 or len(paths) == 1)
    # a bar of the logs only when drawn: tqdm's import (~70 ms of CPU with importlib.metadata) is not paid otherwise
    bar = progress_bar(len(paths), "logs", unit="log") if show and len(paths) > 1 else NullBar()
    stage_bar = StageBar(enabled=show and here, position=1 if len(paths) > 1 else 0)
    failures: list[LogOutcome] = []

    def done(res: LogOutcome) -> None:
        bar.update(1)
        if res.error is not None:
            failures.append(res)

    try:
        combined = analyze_logs(paths, out.url, options, jobs=args.jobs, on_done=done,
                                raise_errors=args.debug, resume=args.resume, scheduler=args.scheduler,
                                workers=args.workers, stages=stage_bar if stage_bar.enabled else None)
    finally:
        bar.close()
        stage_bar.close()
    elapsed = time.perf_counter() - started
    if len(paths) == 1 and failures:
        raise FtoError(failures[0].error or "analysis failed")
    for res in failures:
        print(f"fto-fmi analyze: error: {res.error}", file=sys.stderr)
    emit(args, _result_text(combined, out, len(paths), elapsed),
         {"out": out.url, "elapsed_s": round(elapsed, 3), **to_json_data(combined)})
    return 2 if failures else 0
