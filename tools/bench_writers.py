"""Benchmark: the table and overlay writers (``estimates.csv`` + ``estimates.parquet``, ``overlay.mcap``) of
one analysed log, this tree's against an earlier revision's, side by side in one process.

One analysis of the log (``tools/make_sample_logs.py --samples N``, FTO + ESO + GMO), then the sinks
``tables`` and ``overlay`` of the revision ``--old`` (default: main before the writers' work, exported with
:func:`bench_logs.export_package` as the package ``fto_fmi_old``) and of this tree, alternating ``--repeat``
times, each into a fresh folder (the CLI writes into a fresh staging folder). CPU seconds are those of the
process (the Parquet writer and any compression run in threads); wall seconds are printed with the load
average beside them (the machine is shared). Then the outputs are compared:

- ``estimates.csv``: byte for byte;
- ``estimates.parquet``: the same columns and float64 bit patterns, read back by pyarrow and by pandas;
- ``overlay.mcap``: byte for byte, or else (slow: the ``mcap`` library's reader in Python, minutes for
  5·10^6 messages; ``--no-compare`` skips it) the same messages (topic, log time, publish time, payload
  bytes) in the same order when read in log-time order by the ``mcap`` library with CRCs checked, the same
  schemas, channels, metadata and statistics (message counts by topic, time range).

``--sinks overlay`` times only the overlay (goal of issue 15: 0.35 CPU-s for the 10^6-sample log), e.g.
against main with ``--old main``; the CPU of each side is split into user and system time (the system time
is mostly the kernel copying the file into the page cache: it grows with the file's size).

The last line of output is one JSON object.

    .venv/bin/python tools/bench_writers.py [--samples 1000000] [--repeat 2] [--log FILE] [--old REV]
                                            [--sinks tables,overlay] [--no-compare]
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from bench_logs import export_package, given_or_made_log, print_load_and_json, ratio

ROOT = Path(__file__).resolve().parents[1]
OBSERVERS = ("FTO", "ESO", "GMO")
#: main before the writers' work of issue 15 (point 5)
OLD_REV = "081b601"
SINKS = ("tables", "overlay")
#: CPU-s goals of issue 15 for the 10^6-sample log
GOALS = {"overlay": 0.35, "both": 0.8}


def _cpu() -> float:
    """CPU seconds (user + sys) of this process, every thread."""
    t = os.times()
    return t.user + t.system


def _sys() -> float:
    """System CPU seconds of this process."""
    return os.times().system


def _parquet_same(a: Path, b: Path) -> bool:
    """Both Parquet files read back (pyarrow, pandas) to the same columns and float64 bit patterns."""
    import pandas as pd
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.column_names != tb.column_names or ta.schema != tb.schema:
        return False
    pa_, pb_ = pd.read_parquet(a), pd.read_parquet(b)
    if list(pa_.columns) != list(pb_.columns):
        return False
    for name in ta.column_names:
        for x, y in ((ta.column(name).to_numpy(), tb.column(name).to_numpy()),
                     (pa_[name].to_numpy(), pb_[name].to_numpy())):
            if x.dtype != y.dtype or not np.array_equal(x.view(np.uint64), y.view(np.uint64)):
                return False
    return True


def _file_digest(path: Path) -> str:
    import hashlib

    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _mcap_content(path: Path) -> tuple[Any, ...]:
    """What a reader of the MCAP gets: messages in log-time order (topic, log time, publish time, bytes,
    hashed together), schemas, channels (by topic), metadata, statistics by topic."""
    import hashlib

    from mcap.reader import make_reader

    digest = hashlib.sha256()
    n = 0
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            digest.update(channel.topic.encode() + message.log_time.to_bytes(8, "little")
                          + message.publish_time.to_bytes(8, "little") + message.data)
            n += 1
        metadata = sorted((m.name, tuple(sorted(m.metadata.items()))) for m in reader.iter_metadata())
    stats = summary.statistics
    topic_of = {c.id: c.topic for c in summary.channels.values()}
    schema_of = {s.id: (s.name, s.encoding, s.data) for s in summary.schemas.values()}
    channels = sorted((c.topic, c.message_encoding, schema_of.get(c.schema_id), tuple(sorted(c.metadata.items())))
                      for c in summary.channels.values())
    counts = sorted((topic_of[c], k) for c, k in stats.channel_message_counts.items())
    return (n, digest.hexdigest(), channels, metadata, counts, stats.message_count, stats.message_start_time,
            stats.message_end_time, stats.schema_count, stats.channel_count, stats.metadata_count)


def main(argv: list[str] | None = None) -> int:
    """Make the log, time old and new writers side by side, compare their outputs, print the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=2, help="rounds of old and new (best of each is reported)")
    ap.add_argument("--log", type=Path, help="use this MCAP instead of generating one")
    ap.add_argument("--old", default=OLD_REV, help=f"git revision to compare with (default {OLD_REV})")
    ap.add_argument("--sinks", default=",".join(SINKS), help="comma-separated: tables, overlay")
    ap.add_argument("--no-compare", action="store_true", help="skip the slow message-by-message overlay check")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.samples < 10:
        ap.error("--repeat must be >= 1 and --samples >= 10")
    sinks = tuple(x for x in args.sinks.split(",") if x)
    if not sinks or set(sinks) - set(SINKS):
        ap.error(f"--sinks: some of {', '.join(SINKS)}")
    from fto_fmi import analysis as an
    from fto_fmi.analysis.sinks import LogJob, sink_module

    work = Path(tempfile.mkdtemp(prefix="bench_writers."))
    try:
        sys.path.insert(0, str(export_package(args.old, work / "old", name="fto_fmi_old", with_core=True)))
        log = given_or_made_log(args.log, args.samples, work)
        opts = an.AnalyzeOptions(observers=OBSERVERS)
        analysis = an.run_analysis(an.read_samples(log, opts), opts, name="long")
        job = LogJob(log, log.name, opts)
        sides = {"old": lambda s: importlib.import_module(f"fto_fmi_old.analysis.sinks.{s}"),
                 "new": sink_module}
        load_before = os.getloadavg()
        cpu: dict[str, dict[str, list[float]]] = {s: {"old": [], "new": []} for s in sinks}
        sys_: dict[str, dict[str, list[float]]] = {s: {"old": [], "new": []} for s in sinks}
        wall: dict[str, dict[str, list[float]]] = {s: {"old": [], "new": []} for s in sinks}
        folders: dict[str, Path] = {}
        for k in range(args.repeat):
            for side, module_of in sides.items():
                for sink in sinks:
                    folder = work / f"{side}-{sink}-{k}"
                    folder.mkdir()
                    write: Callable[..., list[str]] = module_of(sink).write
                    c, sy, t = _cpu(), _sys(), time.perf_counter()
                    write(analysis, folder, job)
                    cpu[sink][side].append(_cpu() - c)
                    sys_[sink][side].append(_sys() - sy)
                    wall[sink][side].append(time.perf_counter() - t)
                    if k == args.repeat - 1:
                        folders[f"{side}-{sink}"] = folder
                    else:
                        shutil.rmtree(folder)
        result: dict[str, Any] = {"bench": "writers", "samples": len(analysis.samples), "repeat": args.repeat,
                                  "old_rev": args.old}
        for sink in sinks:
            best = {side: min(cpu[sink][side]) for side in sides}
            at = {side: cpu[sink][side].index(best[side]) for side in sides}
            result[sink] = {"cpu_old_s": round(best["old"], 3), "cpu_new_s": round(best["new"], 3),
                            "ratio": ratio(best["old"], best["new"]),
                            "sys_old_s": round(sys_[sink]["old"][at["old"]], 3),
                            "sys_new_s": round(sys_[sink]["new"][at["new"]], 3),
                            "wall_old_s": round(min(wall[sink]["old"]), 3),
                            "wall_new_s": round(min(wall[sink]["new"]), 3)}
            if sink in GOALS:
                result[sink] |= {"goal_cpu_s": GOALS[sink], "ratio_to_goal": round(best["new"] / GOALS[sink], 3)}
            print(f"{sink}: old {best['old']:.3f} CPU-s (sys {result[sink]['sys_old_s']:.3f}), new {best['new']:.3f}"
                  f" CPU-s (sys {result[sink]['sys_new_s']:.3f}) ({ratio(best['old'], best['new'])}x less); wall "
                  f"{result[sink]['wall_old_s']:.2f} -> {result[sink]['wall_new_s']:.2f} s")
        if set(sinks) == set(SINKS):
            both_old = result["tables"]["cpu_old_s"] + result["overlay"]["cpu_old_s"]
            both_new = result["tables"]["cpu_new_s"] + result["overlay"]["cpu_new_s"]
            result["both"] = {"cpu_old_s": round(both_old, 3), "cpu_new_s": round(both_new, 3),
                              "ratio": ratio(both_old, both_new), "goal_cpu_s": GOALS["both"],
                              "ratio_to_goal": round(both_new / GOALS["both"], 3)}
            print(f"tables + overlay: {both_old:.3f} -> {both_new:.3f} CPU-s ({ratio(both_old, both_new)}x; goal "
                  f"{GOALS['both']} CPU-s)")

        same: dict[str, bool | None] = {}
        sizes: dict[str, dict[str, int]] = {}
        if "tables" in sinks:
            old_t, new_t = folders["old-tables"], folders["new-tables"]
            same["csv_bytes"] = (old_t / "estimates.csv").read_bytes() == (new_t / "estimates.csv").read_bytes()
            same["parquet_values"] = _parquet_same(old_t / "estimates.parquet", new_t / "estimates.parquet")
            for name in ("estimates.csv", "estimates.parquet"):
                sizes[name] = {side: (folders[f"{side}-tables"] / name).stat().st_size for side in sides}
        if "overlay" in sinks:
            old_o, new_o = folders["old-overlay"] / "overlay.mcap", folders["new-overlay"] / "overlay.mcap"
            same["overlay_bytes"] = _file_digest(old_o) == _file_digest(new_o)
            same["overlay_messages"] = (True if same["overlay_bytes"] else None if args.no_compare
                                        else _mcap_content(old_o) == _mcap_content(new_o))
            sizes["overlay.mcap"] = {"old": old_o.stat().st_size, "new": new_o.stat().st_size}
        result["same"] = same
        result["bytes"] = sizes
        print("same output: " + ", ".join(f"{k} {v}" for k, v in same.items()) + "; sizes "
              + ", ".join(f"{k} {v['old'] / 1e6:.1f} -> {v['new'] / 1e6:.1f} MB" for k, v in sizes.items()))
        print_load_and_json(result, load_before)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
