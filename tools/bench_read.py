"""Benchmark: CPU time of ``analyze``'s ``read`` and ``estimate_detect_score`` stages, this tree against a
baseline commit, in one run (issue 15 goal 5: read <= 0.6 s, estimate + detect + score <= 0.6 s CPU on
the 10^6-sample 2-DOF MCAP, FTO + ESO + GMO; ``--read-only``: the read alone, e.g. ``--baseline main``).

The baseline is the package as it was at ``--baseline`` (a git revision; default the commit before this
tool's first change to the readers, ``0b2c665``), exported with ``git archive`` into a temporary folder
beside a copy of the compiled core; the two trees run alternately in child processes (``--repeat`` times
each, the smallest CPU time counts), each child timing
``read_samples`` then ``run_analysis`` in CPU seconds (user + sys), with glibc's allocator set as
``analyze`` sets it (:func:`fto_fmi.analysis.memory.return_freed_memory`), and the peak RSS of that child
after the read and at its end (read + analysis, no outputs). The children also write their samples (with
both clocks), estimates and summary, and the tool checks that both trees give the same numbers (bit for
bit: same machine, same process kind).

The last line of output is one JSON object.

    .venv/bin/python tools/bench_read.py [--log FILE | --samples 1000000] [--repeat 3] [--baseline REV] [--read-only]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_logs import export_package, given_or_made_log, ratio

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "0b2c665"
GOALS = {"read": 0.6, "estimate_detect_score": 0.6}
OBSERVERS = ("FTO", "ESO", "GMO")

#: What a child runs: read, then analyse, timed in CPU seconds; results pickled for the comparison.
CHILD = r"""
import os, pickle, sys
from fto_fmi.analysis.memory import return_freed_memory
return_freed_memory()
from fto_fmi import analysis as an
def cpu():
    t = os.times()
    return t.user + t.system
def peak_rss():  # bytes; VmHWM is this process's own (ru_maxrss keeps the parent's peak across exec)
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmHWM:"))
opts = an.AnalyzeOptions(observers=tuple(sys.argv[3].split(",")))
c = cpu(); s = an.read_samples(sys.argv[1], opts); read = cpu() - c
rss_read = peak_rss()
cpus = {"read": read}
if sys.argv[4] == "all":
    c = cpu(); r = an.run_analysis(s, opts, name="bench"); cpus["estimate_detect_score"] = cpu() - c
rss = peak_rss()
report = s.meta["read_report"]
import fto_fmi
clock = s.meta.get("clock") or {"stamp_ns": None, "log_ns": None}  # a CAN log has no message clocks
out = {"cpu": cpus, "rss": rss, "rss_read": rss_read, "package": fto_fmi.__file__,
       "arrays": {k: getattr(s, k) for k in ("t", "q", "qd", "tau", "tau_ext_ref")}
                 | {"stamp_ns": clock["stamp_ns"], "log_ns": clock["log_ns"]},
       "estimates": dict(r.estimates.tau_ext) if sys.argv[4] == "all" else {},
       "summary": r.summary.to_json() if sys.argv[4] == "all" else None,
       "report": (dict(report.counters), list(report.warnings))}
with open(sys.argv[2], "wb") as fh:
    pickle.dump(out, fh)
"""


def _child(src: Path | None, log: Path, out: Path, stages: str = "all") -> dict[str, object]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    subprocess.run([sys.executable, "-c", CHILD, str(log), str(out), ",".join(OBSERVERS), stages], check=True, env=env,
                   cwd=str(src or ROOT))
    with open(out, "rb") as fh:
        return pickle.load(fh)  # noqa: S301 - our own child's file


def _same(a: dict[str, object], b: dict[str, object]) -> list[str]:
    """Names of the results that differ between two children."""
    import numpy as np

    bad = []
    for key in ("arrays", "estimates"):
        for name, x in a[key].items():  # type: ignore[attr-defined]
            y = b[key][name]  # type: ignore[index]
            if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y)):
                bad.append(f"{key}.{name}")
    bad += [key for key in ("summary", "report") if a[key] != b[key]]
    return bad


def main(argv: list[str] | None = None) -> int:
    """Export the baseline, run both trees alternately, print the per-stage CPU, ratios and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, help="the log to read, an absolute path (default: generate an MCAP; a "
                    "CAN log reads with the packaged arm joint map)")
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each tree (smallest CPU time counts)")
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare with")
    ap.add_argument("--read-only", action="store_true",
                    help="time the read alone (no analysis; the peak RSS is then the read's)")
    args = ap.parse_args(argv)
    goals = {"read": GOALS["read"]} if args.read_only else GOALS
    stages = "read" if args.read_only else "all"
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    work = Path(tempfile.mkdtemp(prefix="bench_read."))
    try:
        log = given_or_made_log(args.log, args.samples, work)
        base_src = export_package(args.baseline, work / "baseline", with_core=True)
        load_before = os.getloadavg()
        t0 = time.perf_counter()
        runs: dict[str, list[dict[str, object]]] = {"baseline": [], "this": []}
        for k in range(args.repeat):  # (alternating; the results of the first run of each kept for the check)
            for side in (("baseline", "this") if k % 2 == 0 else ("this", "baseline")):
                got = _child(base_src if side == "baseline" else None, log, work / f"{side}{k}.pkl", stages)
                if k:
                    got = {key: got[key] for key in ("cpu", "rss", "rss_read", "package")}
                runs[side].append(got)
        wall = time.perf_counter() - t0
        load = os.getloadavg()
        differ = _same(runs["baseline"][0], runs["this"][0])
        best = {side: {stage: min(r["cpu"][stage] for r in rs) for stage in goals}  # type: ignore[index]
                for side, rs in runs.items()}
        rss = {side: max(int(r["rss"]) for r in rs) for side, rs in runs.items()}  # type: ignore[call-overload]
        rss_read = {side: max(int(r["rss_read"]) for r in rs) for side, rs in runs.items()}  # type: ignore[call-overload]
        print(f"{log} ({log.stat().st_size / 1e6:.1f} MB), {','.join(OBSERVERS)}; best CPU of {args.repeat} "
              f"runs per tree; load average (1 min) {load_before[0]:.2f} before, {load[0]:.2f} after, on "
              f"{os.cpu_count()} CPUs ({wall:.0f} s)")
        for stage, goal in goals.items():
            b, t = best["baseline"][stage], best["this"][stage]
            print(f"  {stage:<22s} baseline {b:6.2f} s   this {t:6.2f} s   {b / t:5.2f}x faster   "
                  f"goal {goal:.1f} s (ratio {t / goal:.2f})")
        this_rss = ", ".join(f"{int(r['rss']) / 1e6:.0f}" for r in runs["this"])  # type: ignore[call-overload]
        print(f"  peak RSS (read + analysis) baseline {rss['baseline'] / 1e6:.0f} MB, this "
              f"{rss['this'] / 1e6:.0f} MB (runs: {this_rss} MB; package {runs['this'][0]['package']})")
        print(f"  peak RSS of the read baseline {rss_read['baseline'] / 1e6:.0f} MB, this "
              f"{rss_read['this'] / 1e6:.0f} MB")
        print("  results: " + ("identical (samples, estimates, summary, read report)" if not differ
                               else f"DIFFER in {', '.join(differ)}"))
        result = {"bench": "read", "log": str(log), "baseline": args.baseline, "repeat": args.repeat,
                  "cpu_s": {side: {k: round(v, 3) for k, v in b.items()} for side, b in best.items()},
                  "cpu_runs_s": {side: [{k: round(float(v), 3) for k, v in r["cpu"].items()}  # type: ignore[attr-defined]
                                        for r in rs] for side, rs in runs.items()},
                  "speedup": {k: ratio(best["baseline"][k], best["this"][k]) for k in goals},
                  "goal_s": goals, "ratio_to_goal": {k: round(best["this"][k] / g, 3) for k, g in goals.items()},
                  "read_only": args.read_only,
                  "peak_rss_mb": {side: round(v / 1e6, 1) for side, v in rss.items()},
                  "peak_rss_read_mb": {side: round(v / 1e6, 1) for side, v in rss_read.items()},
                  "identical": not differ, "differ": differ, "cpus": os.cpu_count(),
                  "load_1min_before": round(load_before[0], 2), "load_1min": round(load[0], 2)}
        print(json.dumps(result))
        return 0 if not differ else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
