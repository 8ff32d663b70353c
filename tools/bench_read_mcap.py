"""Benchmark: the MCAP JointState read (``read_mcap``) of this tree against a baseline commit's, in one
process on the same log (issue 15 item 5, the read's share: <= 0.5 s wall for the 10^6-sample 2-DOF MCAP).

The baseline is the package at ``--baseline`` (a git revision; default ``9fd3a90``, main before the
read's worker threads and structured-view decoder), exported with ``git archive`` into a temporary folder
as the package ``fto_fmi_base`` (the package imports itself relatively only, so both trees load side by
side). The two reads alternate (``--repeat`` times each, after one warm-up read each: imports, page
cache); each is timed in wall seconds, process CPU seconds (user + system, every thread: the workers'
decompression included) and the main thread's CPU seconds (the critical path when the workers keep up),
with the 1-minute load average beside it (the machine is shared: compare CPU; walls are only comparable
at equal load). Both reads must give the same arrays bit for bit (t, q, qd, tau, tau_ext_ref, both
clocks) and the same read report.

The last line of output is one JSON object.

    .venv/bin/python tools/bench_read_mcap.py [--log FILE | --samples 1000000] [--repeat 3] [--baseline REV]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench_logs import export_package, given_or_made_log

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "9fd3a90"
GOAL_WALL_S = 0.5
ARRAYS = ("t", "q", "qd", "tau", "tau_ext_ref")


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def _timed(read: Callable[[str], Any], log: Path) -> tuple[dict[str, float], Any]:
    load = os.getloadavg()[0]
    w, c, m = time.perf_counter(), _cpu(), time.thread_time()
    samples = read(str(log))
    out = {"wall_s": time.perf_counter() - w, "cpu_s": _cpu() - c, "main_thread_cpu_s": time.thread_time() - m,
           "load_1min": load}
    return out, samples


def _differences(a: Any, b: Any) -> list[str]:
    """Names of what differs between two reads' samples (bit for bit)."""
    import numpy as np

    bad = []
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if (x is None) != (y is None) or (x is not None and (x.dtype != y.dtype or x.shape != y.shape
                                                             or x.tobytes() != y.tobytes())):
            bad.append(name)
    for key in ("stamp_ns", "log_ns"):
        if not np.array_equal(a.meta["clock"][key], b.meta["clock"][key]):
            bad.append(f"clock.{key}")
    ra, rb = a.meta["read_report"], b.meta["read_report"]
    if (dict(ra.counters), list(ra.warnings)) != (dict(rb.counters), list(rb.warnings)):
        bad.append("read_report")
    return bad


def main(argv: list[str] | None = None) -> int:
    """Export the baseline, read the log alternately with both trees, print the figures and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, help="the MCAP to read (default: generate one)")
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=3, help="timed reads of each tree (alternating)")
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare with")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    work = Path(tempfile.mkdtemp(prefix="bench_read_mcap."))
    try:
        log = given_or_made_log(args.log, args.samples, work)
        sys.path.insert(0, str(export_package(args.baseline, work / "baseline", name="fto_fmi_base")))
        readers = {"baseline": importlib.import_module("fto_fmi_base.logs.mcap_io").read_mcap,
                   "this": importlib.import_module("fto_fmi.logs.mcap_io").read_mcap}
        first = {side: read(str(log)) for side, read in readers.items()}  # warm-up (imports, page cache)
        differ = _differences(first["baseline"], first["this"])
        runs: dict[str, list[dict[str, float]]] = {side: [] for side in readers}
        for k in range(args.repeat):
            for side in (("baseline", "this") if k % 2 == 0 else ("this", "baseline")):
                figures, _samples = _timed(readers[side], log)
                runs[side].append(figures)
        best = {side: {key: min(r[key] for r in rs) for key in ("wall_s", "cpu_s", "main_thread_cpu_s")}
                for side, rs in runs.items()}
        median = {side: {key: statistics.median(r[key] for r in rs) for key in ("wall_s", "cpu_s")}
                  for side, rs in runs.items()}
        loads = [r["load_1min"] for rs in runs.values() for r in rs]
        print(f"{log} ({log.stat().st_size / 1e6:.1f} MB, {first['this'].t.size} samples); {args.repeat} reads "
              f"per tree, alternating; load average (1 min) {min(loads):.2f}..{max(loads):.2f} on "
              f"{os.cpu_count()} CPUs")
        for side, rs in runs.items():
            cells = "  ".join(f"{r['wall_s']:.2f}/{r['cpu_s']:.2f}/{r['main_thread_cpu_s']:.2f}@{r['load_1min']:.1f}"
                              for r in rs)
            print(f"  {side:<8s} wall/CPU/main-thread CPU s @load: {cells}")
        for key, label in (("cpu_s", "process CPU"), ("main_thread_cpu_s", "main-thread CPU"), ("wall_s", "wall")):
            b, t = best["baseline"][key], best["this"][key]
            print(f"  best {label:<16s} baseline {b:6.3f} s   this {t:6.3f} s   {b / t:5.2f}x")
        print(f"  goal: read <= {GOAL_WALL_S} s wall (best this {best['this']['wall_s']:.3f} s, ratio "
              f"{best['this']['wall_s'] / GOAL_WALL_S:.2f}; at load {min(loads):.1f}, not an idle machine)")
        print("  results: " + ("identical (arrays, clocks, read report)" if not differ
                               else f"DIFFER in {', '.join(differ)}"))
        result = {"bench": "read_mcap", "log": str(log), "samples": int(first["this"].t.size),
                  "baseline": args.baseline, "repeat": args.repeat,
                  "best": {side: {k: round(v, 3) for k, v in b.items()} for side, b in best.items()},
                  "median": {side: {k: round(v, 3) for k, v in m.items()} for side, m in median.items()},
                  "runs": {side: [{k: round(v, 3) for k, v in r.items()} for r in rs] for side, rs in runs.items()},
                  "speedup": {k: round(best["baseline"][k] / best["this"][k], 3)
                              for k in ("wall_s", "cpu_s", "main_thread_cpu_s")},
                  "goal_wall_s": GOAL_WALL_S, "ratio_to_goal": round(best["this"]["wall_s"] / GOAL_WALL_S, 3),
                  "identical": not differ, "differ": differ, "cpus": os.cpu_count(),
                  "load_1min": [round(min(loads), 2), round(max(loads), 2)]}
        print(json.dumps(result))
        return 0 if not differ else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
