"""Benchmark: peak RSS of ``fto-fmi analyze --no-plots`` against the log's length; goal (issue 15): a
10⁸-sample log (28 h at 1 kHz) in <= 1 GB, which needs an analysis in chunks.

``analyze`` today reads the whole log into memory before it estimates (the readers assemble the record
whole: clock checks, gaps, resets, velocities), so its peak RSS grows with the samples. This benchmark
measures how: for each ``--samples`` size it makes a log with ``tools/make_sample_logs.py`` (not timed, not
kept), runs ``fto-fmi analyze LOG --no-plots`` (FTO, ESO, GMO; tables, events, overlay, report) in a child
process and reads its peak RSS (``os.wait4``), wall and CPU time (user + sys). It fits RSS = a + b·N over the
sizes measured and prints the RSS that fit gives at 10⁸ samples beside the goal — a projection, said as such,
not a measurement. The last line is one JSON object.

    .venv/bin/python tools/bench_analyze_chunked.py [--samples 100000 1000000 3000000]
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

ROOT = Path(__file__).resolve().parents[1]
GOAL_BYTES = 10**9
GOAL_SAMPLES = 10**8


def _run(log: Path, out: Path) -> tuple[float, float, int]:
    """Wall (s), CPU (user + sys, s) and peak RSS (bytes) of one ``fto-fmi analyze --no-plots`` run."""
    exe = Path(sys.executable).with_name("fto-fmi")
    t = time.perf_counter()
    proc = subprocess.Popen([str(exe), "analyze", str(log), "--no-plots", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise SystemExit(f"bench_analyze_chunked: fto-fmi analyze failed: {err.strip()}")
    return wall, float(usage.ru_utime + usage.ru_stime), int(usage.ru_maxrss) * 1024


def main(argv: list[str] | None = None) -> int:
    """Measure each size, fit, print the projection and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, nargs="+", default=[100_000, 1_000_000, 3_000_000],
                    help="log sizes to measure (samples; at least two)")
    args = ap.parse_args(argv)
    sizes = sorted(set(args.samples))
    if len(sizes) < 2 or sizes[0] < 10_000:
        ap.error("give at least two sizes of >= 10000 samples")
    rows = []
    for n in sizes:
        work = Path(tempfile.mkdtemp(prefix="bench_chunked."))
        try:
            log = work / "long.mcap"
            subprocess.run([sys.executable, str(ROOT / "tools" / "make_sample_logs.py"), "--samples", str(n),
                            "--out", str(log)], check=True, stdout=subprocess.DEVNULL)
            wall, cpu, rss = _run(log, work / "out")
            load = os.getloadavg()[0]
            rows.append({"samples": n, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                         "peak_rss_mb": round(rss / 1e6, 1), "load_1min": round(load, 2)})
            print(f"{n:>11d} samples: peak RSS {rss / 1e6:7.1f} MB, wall {wall:6.2f} s, CPU {cpu:6.2f} s "
                  f"(load {load:.2f})", flush=True)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    xs = [float(r["samples"]) for r in rows]
    ys = [float(r["peak_rss_mb"]) * 1e6 for r in rows]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum((x - mx) ** 2 for x in xs)
    base = my - slope * mx
    projected = base + slope * GOAL_SAMPLES
    print(f"RSS grows {slope:.0f} bytes per sample (fit over {len(rows)} sizes, {base / 1e6:.0f} MB at 0): "
          f"projected {projected / 1e9:.1f} GB at {GOAL_SAMPLES:.0e} samples against the goal of "
          f"{GOAL_BYTES / 1e9:.0f} GB (ratio {projected / GOAL_BYTES:.1f}; a projection of the whole-log path, "
          "not a measurement: an analysis in chunks is not built yet)")
    print(json.dumps({"bench": "analyze_chunked", "path": "whole-log (no chunked analysis yet)", "runs": rows,
                      "bytes_per_sample": round(slope, 1), "base_mb": round(base / 1e6, 1),
                      "projected_rss_gb_at_1e8": round(projected / 1e9, 2), "goal_gb": GOAL_BYTES / 1e9,
                      "projected_ratio_to_goal": round(projected / GOAL_BYTES, 2), "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
