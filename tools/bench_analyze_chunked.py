"""Benchmark: peak RSS of ``fto-fmi analyze --no-plots`` against the log's length; goal (issue 15): a
10⁸-sample log (28 h at 1 kHz) in <= 1 GB, by the analysis in chunks (``--chunked always``).

For each ``--samples`` size it makes a 2-DOF MCAP with ``tools/make_sample_logs.py`` (not timed, deleted
after: ~100 B per sample, a 10⁸ log is ~10 GB), runs ``fto-fmi analyze LOG --no-plots --chunked always``
(FTO, ESO, GMO) in a child process and reads its peak RSS (``os.wait4``), wall and CPU time (user + sys),
with the load beside them. What it writes: every output (estimates.csv + .parquet, events.csv, overlay.mcap,
report.html) up to ``--full-max`` samples; above, estimates.parquet, events.csv and the report only
(``--no-csv --no-overlay``): 10⁸ rows of CSV are ~15 GB of text and the overlay ~22 GB, more than the disk
of a benchmark machine, and neither changes the memory. The whole-log path (``--chunked never``) is run at
the sizes up to ``--memory-max`` beside it. It fits RSS = a + b·N over the chunked runs and prints the
largest run's RSS as a ratio to the goal (measured when 10⁸ was run, else the fit's projection, said so).
The last line is one JSON object.

    .venv/bin/python tools/bench_analyze_chunked.py [--samples 1000000 10000000 [100000000]]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_logs import make_sample_log

ROOT = Path(__file__).resolve().parents[1]
GOAL_BYTES = 10**9
GOAL_SAMPLES = 10**8
#: bytes of disk per sample a run needs at most (log ~100 B, Parquet ~55 B, CSV ~135 B, overlay ~220 B)
DISK_FULL, DISK_LEAN = 520, 170


def _run(log: Path, out: Path, extra: list[str]) -> tuple[float, float, int]:
    """Wall (s), CPU (user + sys, s) and peak RSS (bytes) of one ``fto-fmi analyze --no-plots`` run."""
    exe = Path(sys.executable).with_name("fto-fmi")
    t = time.perf_counter()
    proc = subprocess.Popen([str(exe), "analyze", str(log), "--no-plots", "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise SystemExit(f"bench_analyze_chunked: fto-fmi analyze failed: {err.strip()}")
    return wall, float(usage.ru_utime + usage.ru_stime), int(usage.ru_maxrss) * 1024


def main(argv: list[str] | None = None) -> int:
    """Measure each size, fit, print the ratio to the goal and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, nargs="+", default=[1_000_000, 10_000_000],
                    help="log sizes to measure (samples; at least two)")
    ap.add_argument("--full-max", type=int, default=10_000_000,
                    help="largest size written with every output (above: Parquet, events, report only)")
    ap.add_argument("--memory-max", type=int, default=1_000_000,
                    help="largest size also analysed whole in memory (--chunked never), for comparison")
    ap.add_argument("--tmp", type=Path, default=Path(tempfile.gettempdir()), help="where logs and outputs go")
    args = ap.parse_args(argv)
    sizes = sorted(set(args.samples))
    if len(sizes) < 2 or sizes[0] < 10_000:
        ap.error("give at least two sizes of >= 10000 samples")
    rows = []
    for n in sizes:
        full = n <= args.full_max
        need = n * (DISK_FULL if full else DISK_LEAN)
        free = shutil.disk_usage(args.tmp).free
        if need > free:
            print(f"{n:>11d} samples: skipped, needs ~{need / 1e9:.0f} GB of disk, {free / 1e9:.0f} GB free",
                  flush=True)
            continue
        work = Path(tempfile.mkdtemp(prefix="bench_chunked.", dir=args.tmp))
        try:
            log = work / "long.mcap"
            t = time.perf_counter()
            make_sample_log(n, log)
            made = time.perf_counter() - t
            paths = [("chunked", ["--chunked", "always"] + ([] if full else ["--no-csv", "--no-overlay"]))]
            if n <= args.memory_max:
                paths.append(("memory", ["--chunked", "never"]))
            for path, extra in paths:
                out = work / f"out-{path}"
                wall, cpu, rss = _run(log, out, extra)
                load = os.getloadavg()[0]
                written = sorted(p.name for p in (out / "long").iterdir())
                rows.append({"samples": n, "path": path, "outputs": written, "wall_s": round(wall, 1),
                             "cpu_s": round(cpu, 1), "peak_rss_mb": round(rss / 1e6, 1), "load_1min": round(load, 2),
                             "log_mb": round(log.stat().st_size / 1e6, 1), "log_made_s": round(made, 1)})
                print(f"{n:>11d} samples, {path:7s}: peak RSS {rss / 1e6:7.1f} MB, wall {wall:7.1f} s, CPU "
                      f"{cpu:7.1f} s (load {load:.2f}); wrote {', '.join(written)}", flush=True)
                shutil.rmtree(out, ignore_errors=True)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    chunked = [r for r in rows if r["path"] == "chunked"]
    if len(chunked) < 2:
        raise SystemExit("bench_analyze_chunked: fewer than two chunked runs fitted on this disk")
    xs = [float(r["samples"]) for r in chunked]
    ys = [float(r["peak_rss_mb"]) * 1e6 for r in chunked]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum((x - mx) ** 2 for x in xs)
    base = my - slope * mx
    biggest = chunked[-1]
    measured = biggest["samples"] >= GOAL_SAMPLES
    peak = max(ys)
    # a slope below 0 is noise (the peak does not shrink with the log): then the largest peak measured stands
    at_goal = float(biggest["peak_rss_mb"]) * 1e6 if measured else max(base + slope * GOAL_SAMPLES, peak)
    how = (f"measured at {biggest['samples']:.0e} samples" if measured else
           f"projected from {len(chunked)} sizes up to {biggest['samples']:.0e} samples (10^8 not run)")
    if slope <= 0 and not measured:
        how += "; no growth measured: the largest peak so far stands"
    print(f"chunked: RSS grows {slope:.2f} bytes per sample ({base / 1e6:.0f} MB at 0); {at_goal / 1e9:.2f} GB at "
          f"{GOAL_SAMPLES:.0e} samples, {how}; goal {GOAL_BYTES / 1e9:.0f} GB: ratio {at_goal / GOAL_BYTES:.2f}")
    memory = [r for r in rows if r["path"] == "memory"]
    for r in memory:
        c = next(x for x in chunked if x["samples"] == r["samples"])
        print(f"at {r['samples']:.0e} samples the whole-log path peaks at {r['peak_rss_mb']} MB, the chunked one "
              f"at {c['peak_rss_mb']} MB (CPU {r['cpu_s']} s vs {c['cpu_s']} s: the chunked path reads the log twice)")
    print(json.dumps({"bench": "analyze_chunked", "runs": rows, "bytes_per_sample": round(slope, 2),
                      "base_mb": round(base / 1e6, 1), "rss_gb_at_1e8": round(at_goal / 1e9, 3),
                      "at_1e8": "measured" if measured else "projected", "goal_gb": GOAL_BYTES / 1e9,
                      "ratio_to_goal": round(at_goal / GOAL_BYTES, 3), "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
