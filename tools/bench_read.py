"""Benchmark: CPU time of ``analyze``'s ``read`` and ``estimate_detect_score`` stages, this tree against a
baseline commit, in one run (issue 15 item 5: read <= 1.0 s, estimate + detect + score <= 0.6 s CPU on
the 10^6-sample 2-DOF MCAP, FTO + ESO + GMO).

The baseline is the package as it was at ``--baseline`` (a git revision; default the commit before this
tool's first change to the readers, ``0b2c665``), exported with ``git archive`` into a temporary folder
beside a copy of the compiled core; the two trees run alternately in child processes (``--repeat`` times
each, the smallest CPU time counts), each child timing
``read_samples`` then ``run_analysis`` in CPU seconds (user + sys), with glibc's allocator set as
``analyze`` sets it (:func:`fto_fmi.analysis.memory.return_freed_memory`), and the peak RSS of that child
(read + analysis, no outputs). The children also write their samples, estimates and summary, and the
tool checks that both trees give the same numbers (bit for bit: same machine, same process kind).

The last line of output is one JSON object.

    .venv/bin/python tools/bench_read.py [--log FILE | --samples 1000000] [--repeat 3] [--baseline REV]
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

from bench_logs import export_package, given_or_made_log

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "0b2c665"
GOALS = {"read": 1.0, "estimate_detect_score": 0.6}
OBSERVERS = ("FTO", "ESO", "GMO")

#: What a child runs: read, then analyse, timed in CPU seconds; results pickled for the comparison.
CHILD = r"""
import os, pickle, resource, sys
from fto_fmi.analysis.memory import return_freed_memory
return_freed_memory()
from fto_fmi import analysis as an
def cpu():
    t = os.times()
    return t.user + t.system
opts = an.AnalyzeOptions(observers=tuple(sys.argv[3].split(",")))
c = cpu(); s = an.read_samples(sys.argv[1], opts); read = cpu() - c
c = cpu(); r = an.run_analysis(s, opts, name="bench"); eds = cpu() - c
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
report = s.meta["read_report"]
import fto_fmi
out = {"cpu": {"read": read, "estimate_detect_score": eds}, "rss": rss, "package": fto_fmi.__file__,
       "arrays": {k: getattr(s, k) for k in ("t", "q", "qd", "tau", "tau_ext_ref")},
       "estimates": dict(r.estimates.tau_ext), "summary": r.summary.to_json(),
       "report": (dict(report.counters), list(report.warnings))}
with open(sys.argv[2], "wb") as fh:
    pickle.dump(out, fh)
"""


def _child(src: Path | None, log: Path, out: Path) -> dict[str, object]:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    subprocess.run([sys.executable, "-c", CHILD, str(log), str(out), ",".join(OBSERVERS)], check=True, env=env,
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
    ap.add_argument("--log", type=Path, help="the MCAP to read (default: generate one)")
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each tree (smallest CPU time counts)")
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare with")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    work = Path(tempfile.mkdtemp(prefix="bench_read."))
    try:
        log = given_or_made_log(args.log, args.samples, work)
        base_src = export_package(args.baseline, work / "baseline", with_core=True)
        load_before = os.getloadavg()
        t0 = time.perf_counter()
        runs: dict[str, list[dict[str, object]]] = {"baseline": [], "this": []}
        for k in range(args.repeat):
            runs["baseline"].append(_child(base_src, log, work / f"base{k}.pkl"))
            runs["this"].append(_child(None, log, work / f"this{k}.pkl"))
        wall = time.perf_counter() - t0
        load = os.getloadavg()
        differ = _same(runs["baseline"][0], runs["this"][0])
        best = {side: {stage: min(r["cpu"][stage] for r in rs) for stage in GOALS}  # type: ignore[index]
                for side, rs in runs.items()}
        rss = {side: max(int(r["rss"]) for r in rs) for side, rs in runs.items()}  # type: ignore[call-overload]
        print(f"{log} ({log.stat().st_size / 1e6:.1f} MB), {','.join(OBSERVERS)}; best CPU of {args.repeat} "
              f"runs per tree; load average (1 min) {load_before[0]:.2f} before, {load[0]:.2f} after, on "
              f"{os.cpu_count()} CPUs ({wall:.0f} s)")
        for stage, goal in GOALS.items():
            b, t = best["baseline"][stage], best["this"][stage]
            print(f"  {stage:<22s} baseline {b:6.2f} s   this {t:6.2f} s   {b / t:5.2f}x faster   "
                  f"goal {goal:.1f} s (ratio {t / goal:.2f})")
        this_rss = ", ".join(f"{int(r['rss']) / 1e6:.0f}" for r in runs["this"])  # type: ignore[call-overload]
        print(f"  peak RSS (read + analysis) baseline {rss['baseline'] / 1e6:.0f} MB, this "
              f"{rss['this'] / 1e6:.0f} MB (runs: {this_rss} MB; package {runs['this'][0]['package']})")
        print("  results: " + ("identical (samples, estimates, summary, read report)" if not differ
                               else f"DIFFER in {', '.join(differ)}"))
        result = {"bench": "read", "log": str(log), "baseline": args.baseline, "repeat": args.repeat,
                  "cpu_s": {side: {k: round(v, 3) for k, v in b.items()} for side, b in best.items()},
                  "cpu_runs_s": {side: [{k: round(float(v), 3) for k, v in r["cpu"].items()}  # type: ignore[attr-defined]
                                        for r in rs] for side, rs in runs.items()},
                  "speedup": {k: round(best["baseline"][k] / best["this"][k], 3) for k in GOALS},
                  "goal_s": GOALS, "ratio_to_goal": {k: round(best["this"][k] / g, 3) for k, g in GOALS.items()},
                  "peak_rss_mb": {side: round(v / 1e6, 1) for side, v in rss.items()},
                  "identical": not differ, "differ": differ, "cpus": os.cpu_count(),
                  "load_1min_before": round(load_before[0], 2), "load_1min": round(load[0], 2)}
        print(json.dumps(result))
        return 0 if not differ else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
