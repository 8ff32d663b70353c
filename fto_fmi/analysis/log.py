"""One log end to end: read (a local path or a URL) → :func:`~fto_fmi.analysis.compute.run_analysis` →
every sink into a temporary folder → published at ``OUT/<name>/`` (see :mod:`fto_fmi.analysis.store`), so an
interrupted or failed run leaves either the complete previous folder or the complete new one."""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from ..errors import FtoError
from ..samples import JointSamples
from .chunked import use_chunked
from .compute import Analysis, read_samples, run_analysis, without_joint_states
from .options import AnalyzeOptions, Progress
from .progress import StageListener, watch_read
from .sinks import LogJob, wanted_sinks, write_all
from .store import InputStamp, OutputRoot, display_name, input_stamp_in_thread, local_input
from .summary import LogSummary

SUMMARY_FILE = "summary.json"


def write_outputs(analysis: Analysis, source: Path | None, root: OutputRoot | str | os.PathLike[str], name: str,
                  label: str, options: AnalyzeOptions, stages: StageListener | None = None,
                  threads: bool = True) -> LogSummary:
    """Write every output of one log as the folder ``name`` of ``root`` (atomically); return the summary.

    ``stages`` hears the ``write`` stage: one unit per writer (the sinks, the report, the summary), each
    announced by name as it ends. ``threads``: the sinks side by side (see
    :func:`~fto_fmi.analysis.sinks.write_all`); False in a batch worker, where other logs use the cores."""
    def sinks(tmp: Path) -> tuple[list[str], LogSummary]:
        if stages is not None:
            stages.stage("write", float(len(wanted_sinks(options)) + options.report + 1), " writers")
        on_sink = None if stages is None else (lambda sink: stages.advance(1.0, sink))
        return write_all(analysis, tmp, LogJob(source, label, options), threads=threads,
                         on_sink=on_sink), analysis.summary
    return publish_outputs(root, name, options, sinks, stages)


def publish_outputs(root: OutputRoot | str | os.PathLike[str], name: str, options: AnalyzeOptions,
                    produce: Callable[[Path], tuple[list[str], LogSummary]],
                    stages: StageListener | None = None) -> LogSummary:
    """``produce(folder)`` (the outputs written into a staging folder: their names and the summary), then
    the report and summary.json, the folder published as ``name`` of ``root`` atomically; the summary."""
    root = root if isinstance(root, OutputRoot) else OutputRoot(root)
    tmp = root.staging(name)
    try:
        files, summary = produce(tmp)
        if options.report:  # the page lists every output, itself and summary.json included
            from ..report import REPORT_NAME, write_report

            files.append(REPORT_NAME)
            summary.outputs = [*files, SUMMARY_FILE]
            write_report(tmp, summary.to_dict(), summary.outputs)
            if stages is not None:
                stages.advance(1.0, "report")
        summary.outputs = [*files, SUMMARY_FILE]
        (tmp / SUMMARY_FILE).write_text(summary.to_json(), "utf-8")
        root.publish(tmp, name, last=SUMMARY_FILE)
        if stages is not None:
            stages.advance(1.0, "summary")
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise FtoError(f"{root.display(name)}: cannot write the outputs ({exc.strerror or exc}); "
                       "check the --out folder") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def needs_joint_states(analysis: Analysis, source: Path | None, options: AnalyzeOptions) -> bool:
    """Whether a sink writes the measured joint states q, qd, τ: only overlay.mcap, when it does not copy
    its input raw (see :func:`fto_fmi.analysis.sinks.overlay.copies_input`)."""
    from .sinks import overlay

    if not overlay.wanted(options):
        return False
    counters = analysis.summary.read_report.counters
    return not overlay.copies_input(source, bool(counters.get("messages_decompressed")))


def analyze_log(path: str | Path, out_root: str | Path | OutputRoot, name: str, options: AnalyzeOptions,
                progress: Progress | None = None, on_read: Progress | None = None,
                as_log: str | None = None, stages: StageListener | None = None,
                threads: bool = True) -> LogSummary:
    """Read, analyse and write one log (a local path or a URL) into ``out_root/name``; return its summary.

    ``on_read(n)`` hears the number of samples once read; ``progress(k)`` the samples estimated, per chunk;
    ``stages`` every stage (read, estimate, write: see :mod:`fto_fmi.analysis.progress`);
    ``as_log``: the input's name to record when ``path`` is a copy of it (same bytes); ``threads``: see
    :func:`write_outputs` (False also computes the input's checksum in this thread, after the read).
    """
    text = os.fspath(path)
    if stages is not None:
        stages.begin(name)
    with local_input(text) as source:
        stamp = input_stamp_in_thread(text, source, thread=threads)  # the checksum beside the read
        if use_chunked(source, options):
            return _analyze_chunked(source, text, out_root, name, options, progress, on_read, as_log, stamp, stages)
        with watch_read(source, stages):
            samples = read_samples(source, options)
        if on_read is not None:
            on_read(len(samples))
        if stages is not None:
            stages.stage("estimate", float(len(samples)), " samples")
            progress = _both(progress, lambda k: stages.advance(float(k)))
        analysis = run_analysis(samples, options, progress, log=as_log or text, name=name)
        del samples  # (the analysis holds them)
        if not needs_joint_states(analysis, source, options):
            analysis = without_joint_states(analysis)  # q, qd, τ freed before the sinks: -46 MB at 10^6
        if as_log is not None:  # a copy of the input: name the input, not the copy
            analysis.summary.source = as_log
            analysis.summary.read_report.source = as_log
        analysis.summary.input = stamp()
        analysis.summary.options_fingerprint = options.fingerprint()
        return write_outputs(analysis, source, out_root, name, display_name(as_log or text), options, stages,
                             threads=threads)


def _analyze_chunked(source: Path, text: str, out_root: str | Path | OutputRoot, name: str, options: AnalyzeOptions,
                     progress: Progress | None, on_read: Progress | None, as_log: str | None,
                     stamp: Callable[[], InputStamp],
                     stages: StageListener | None) -> LogSummary:
    """:func:`analyze_log` through :func:`fto_fmi.analysis.chunked.analyze_chunked` (read, estimate and write
    as one stage, told per chunk)."""
    from .chunked import analyze_chunked

    def planned(n: int) -> None:
        if on_read is not None:
            on_read(n)
        if stages is not None:
            stages.stage("estimate", float(n), " samples")

    tell = progress if stages is None else _both(progress, lambda k: stages.advance(float(k)))

    def produce(tmp: Path) -> tuple[list[str], LogSummary]:
        result, files = analyze_chunked(source, tmp, options, log=as_log or text, name=name, progress=tell,
                                        on_plan=planned)
        summary = result.summary
        if as_log is not None:
            summary.source = as_log
            summary.read_report.source = as_log
        summary.input = stamp()
        summary.options_fingerprint = options.fingerprint()
        return files, summary
    return publish_outputs(out_root, name, options, produce, stages)


def _both(first: Progress | None, second: Progress) -> Progress:
    """A callback telling ``first`` (if any), then ``second``."""
    if first is None:
        return second

    def tell(k: int) -> None:
        first(k)
        second(k)
    return tell


def analyze_samples(samples: JointSamples, out_root: str | Path | OutputRoot, name: str, options: AnalyzeOptions,
                    progress: Progress | None = None) -> LogSummary:
    """Analyse in-memory samples into ``out_root/name`` (the overlay holds them as read); return the
    summary."""
    analysis = run_analysis(samples, options, progress, log=None, name=name)
    return write_outputs(analysis, None, out_root, name, name, options)
