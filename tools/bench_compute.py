"""Benchmark: one log's compute (estimate + detect + score, FTO/ESO/GMO) one after the other vs in threads,
and the summary's JSON by the walk vs in one orjson pass, in one process; the outputs must be equal.

1. Makes a ``--samples``-sample 2-DOF MCAP with ``tools/make_sample_logs.py`` (not timed) unless ``--log``
   names one, and reads it once (not timed: the read is :mod:`fto_fmi.logs`' benchmark's).
2. Runs :func:`fto_fmi.analysis.compute.run_analysis` with ``threads=False`` (each observer, then each
   observer's detection and scores, one after the other) and ``threads=True`` (the observers in threads
   beside the robot terms, then detection and scores per observer in threads) ``--repeat`` times each,
   alternating which goes first (a burst of other load falls on both), and checks that the estimates are
   bit-identical and the summaries' JSON byte-identical.
3. Times the summary's JSON text (:func:`~fto_fmi.analysis.summary.slow_json_text`: ``walk_json_data`` +
   ``json.dumps(indent=2)``; :func:`~fto_fmi.analysis.summary.fast_json_text`: orjson) and its data
   (``walk_json_data`` vs ``json_data``), checking they are equal.

4. With ``--baseline REV``: the package at that git revision (exported as ``fto_fmi_base``, its own C core
   compiled from that revision's ``fmu/src`` with the install's flags) against this tree, each reading the
   log with its own reader (not timed) and running :func:`run_analysis` (threads as the CLI: default), the
   two alternating ``--repeat`` times; the estimates must be bit-identical and the summaries' JSON
   byte-identical (``baseline_identical``), their CPU ratio is printed. ``--fresh`` also runs each side
   ``--repeat`` times in a fresh child process, alternating: the read and then the analysis as that
   process's first calls (imports and first touches included: what ``tools/bench_analyze.py``'s ``read``
   and ``estimate_detect_score`` stages see), best CPU and wall of each (``fresh_*`` keys).

Reports the best wall and the best CPU time (user + sys of the process: every thread) of each side, their
ratios and the load average; goal (issue 15): estimate + detect + score <= 0.5 CPU-s, the summary's JSON
<= 0.05 s. The last line is one JSON object.

    .venv/bin/python tools/bench_compute.py [--samples 1000000] [--repeat 3] [--log FILE] [--baseline REV [--fresh]]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from bench_logs import build_core_at, export_package, given_or_made_log

ROOT = Path(__file__).resolve().parents[1]
OBSERVERS = ("FTO", "ESO", "GMO")
GOAL_COMPUTE_CPU_S = 0.5
GOAL_JSON_S = 0.05


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def _timed(func: Callable[[], object]) -> tuple[object, float, float]:
    t, c = time.perf_counter(), _cpu()
    value = func()
    return value, time.perf_counter() - t, _cpu() - c


def _baseline_package(rev: str, work: Path) -> Any:
    """``fto_fmi`` at ``rev`` imported as ``fto_fmi_base``, with its own compiled core
    (:func:`bench_logs.build_core_at`) loaded by its ``core`` module."""
    sys.path.insert(0, str(export_package(rev, work / "baseline", name="fto_fmi_base")))
    lib = build_core_at(rev, work / "baseline_core.so", work)
    core = importlib.import_module("fto_fmi_base.core")
    core._library_path = lambda: lib  # (its sources are not beside it: no freshness check either)
    return importlib.import_module("fto_fmi_base.analysis")


#: A fresh process's read and analysis (argv: log, package, baseline core library or ""): one JSON line.
FRESH_CHILD = """
import importlib, json, os, sys, time
log, package, lib = sys.argv[1:4]
if lib:
    from pathlib import Path
    importlib.import_module(package + ".core")._library_path = lambda: Path(lib)
an = importlib.import_module(package + ".analysis")
def cpu():
    t = os.times()
    return t.user + t.system
opts = an.AnalyzeOptions(observers=("FTO", "ESO", "GMO"))
w, c = time.perf_counter(), cpu()
samples = an.read_samples(log, opts)
read = (time.perf_counter() - w, cpu() - c)
w, c = time.perf_counter(), cpu()
an.run_analysis(samples, opts, name="long")
eds = (time.perf_counter() - w, cpu() - c)
print(json.dumps({"read_wall_s": read[0], "read_cpu_s": read[1], "eds_wall_s": eds[0], "eds_cpu_s": eds[1],
                  "load_1min": os.getloadavg()[0]}))
"""


def _fresh_runs(log: Path, work: Path, repeat: int) -> dict[str, object]:
    """Both sides' read and analysis as a fresh process's first calls, alternating; best figures."""
    base_path = str(work / "baseline")
    sides = {"baseline": ("fto_fmi_base", str(work / "baseline_core.so")), "this": ("fto_fmi", "")}
    runs: dict[str, list[dict[str, float]]] = {"baseline": [], "this": []}
    for r in range(repeat):
        for side in (("baseline", "this") if r % 2 == 0 else ("this", "baseline")):
            package, lib = sides[side]
            env = dict(os.environ, PYTHONPATH=base_path) if lib else None
            out = subprocess.run([sys.executable, "-c", FRESH_CHILD, str(log), package, lib], check=True,
                                 capture_output=True, text=True, env=env).stdout
            runs[side].append(json.loads(out.splitlines()[-1]))
    got: dict[str, object] = {}
    for side, rs in runs.items():
        for key in ("read_cpu_s", "read_wall_s", "eds_cpu_s", "eds_wall_s"):
            got[f"fresh_{side}_{key}"] = round(min(x[key] for x in rs), 3)
        got[f"fresh_{side}_read_eds_cpu_s"] = round(min(x["read_cpu_s"] + x["eds_cpu_s"] for x in rs), 3)
    got["fresh_load_1min"] = [round(min(x["load_1min"] for rs in runs.values() for x in rs), 2),
                              round(max(x["load_1min"] for rs in runs.values() for x in rs), 2)]
    return got


def _against_baseline(rev: str, log: Path, work: Path, repeat: int, samples: Any
                      ) -> dict[str, object]:
    """The baseline's run_analysis against this tree's, alternating; figures and whether they agree."""
    from fto_fmi.analysis import AnalyzeOptions
    from fto_fmi.analysis.compute import run_analysis
    from fto_fmi.analysis.summary import slow_json_text

    base = _baseline_package(rev, work)
    base_summary = importlib.import_module("fto_fmi_base.analysis.summary")
    base_opts = base.AnalyzeOptions(observers=OBSERVERS)
    base_samples = base.read_samples(log, base_opts)
    opts = AnalyzeOptions(observers=OBSERVERS)
    sides: dict[str, Callable[[], object]] = {
        "baseline": lambda: base.run_analysis(base_samples, base_opts, name="long"),
        "this": lambda: run_analysis(samples, opts, name="long")}
    runs: dict[str, list[tuple[float, float]]] = {"baseline": [], "this": []}
    got: dict[str, Any] = {}
    for r in range(repeat):
        for side in (("baseline", "this") if r % 2 == 0 else ("this", "baseline")):
            got[side], wall, cpu = _timed(sides[side])
            runs[side].append((wall, cpu))
    same = all(np.array_equal(got["baseline"].estimates.tau_ext[nm], got["this"].estimates.tau_ext[nm])
               for nm in OBSERVERS)
    same = same and base_summary.slow_json_text(got["baseline"].summary) == slow_json_text(got["this"].summary)
    best = {side: (min(w for w, _ in rs), min(c for _, c in rs)) for side, rs in runs.items()}
    return {"baseline": rev, "baseline_wall_s": round(best["baseline"][0], 3),
            "baseline_cpu_s": round(best["baseline"][1], 3), "this_wall_s": round(best["this"][0], 3),
            "this_cpu_s": round(best["this"][1], 3),
            "baseline_cpu_speedup": round(best["baseline"][1] / best["this"][1], 3),
            "baseline_runs": [[round(w, 3), round(c, 3)] for w, c in runs["baseline"]],
            "this_runs": [[round(w, 3), round(c, 3)] for w, c in runs["this"]],
            "baseline_identical": bool(same)}


def main(argv: list[str] | None = None) -> int:
    """Make/read the log, time both sides alternately, check equality, print the ratios and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each side (best reported)")
    ap.add_argument("--log", type=Path, help="use this MCAP instead of generating one")
    ap.add_argument("--baseline", help="also time the package at this git revision against this tree")
    ap.add_argument("--fresh", action="store_true", help="with --baseline: also each side in fresh processes")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.samples < 1000:
        ap.error("--repeat must be >= 1 and --samples >= 1000")
    from fto_fmi.analysis import AnalyzeOptions, read_samples
    from fto_fmi.analysis.compute import run_analysis
    from fto_fmi.analysis.summary import fast_json_text, json_data, slow_json_text, walk_json_data

    against: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix="bench_compute.") as tmp:
        log = given_or_made_log(args.log, args.samples, Path(tmp))
        opts = AnalyzeOptions(observers=OBSERVERS)
        samples = read_samples(log, opts)
        if args.baseline:
            against = _against_baseline(args.baseline, log, Path(tmp), args.repeat, samples)
            if args.fresh:
                against.update(_fresh_runs(log, Path(tmp), args.repeat))
    load_before = os.getloadavg()
    runs: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
    results: dict[bool, object] = {}
    for r in range(args.repeat):
        for threads in ((False, True) if r % 2 == 0 else (True, False)):
            res, wall, cpu = _timed(lambda: run_analysis(samples, opts, name="long", threads=threads))  # noqa: B023
            runs[threads].append((wall, cpu))
            results[threads] = res
    serial, threaded = results[False], results[True]
    for name in OBSERVERS:
        if not np.array_equal(serial.estimates.tau_ext[name], threaded.estimates.tau_ext[name]):  # type: ignore[attr-defined]
            raise SystemExit(f"bench_compute: {name}'s estimates differ between the two paths")
    summary = threaded.summary  # type: ignore[attr-defined]
    if slow_json_text(serial.summary) != slow_json_text(summary):  # type: ignore[attr-defined]
        raise SystemExit("bench_compute: the summaries differ between the two paths")
    json_runs: dict[str, list[tuple[float, float]]] = {k: [] for k in ("walk_text", "orjson_text", "walk_data",
                                                                         "orjson_data")}
    funcs = {"walk_text": slow_json_text, "orjson_text": fast_json_text, "walk_data": walk_json_data,
             "orjson_data": json_data}
    for _ in range(args.repeat):
        for key, func in funcs.items():
            _, wall, cpu = _timed(lambda: func(summary))  # noqa: B023
            json_runs[key].append((wall, cpu))
    if fast_json_text(summary) != slow_json_text(summary) or json_data(summary) != walk_json_data(summary):
        raise SystemExit("bench_compute: the summary's JSON differs between the walk and orjson")
    load = os.getloadavg()

    def best(rs: list[tuple[float, float]]) -> tuple[float, float]:
        return min(w for w, _ in rs), min(c for _, c in rs)

    (sw, sc), (tw, tc) = best(runs[False]), best(runs[True])
    print(f"run_analysis ({','.join(OBSERVERS)}) of {len(samples)} samples, best of {args.repeat}: one after the "
          f"other wall {sw:.3f} s CPU {sc:.3f} s; threads wall {tw:.3f} s CPU {tc:.3f} s "
          f"(wall {sw / tw:.2f}x, CPU ratio {tc / sc:.2f}; goal {GOAL_COMPUTE_CPU_S} CPU-s, ratio "
          f"{tc / GOAL_COMPUTE_CPU_S:.2f}); estimates bit-identical, summaries byte-identical")
    jb = {k: best(v) for k, v in json_runs.items()}
    print(f"summary JSON text: walk + json.dumps {jb['walk_text'][0]:.4f} s (CPU {jb['walk_text'][1]:.4f}), "
          f"orjson {jb['orjson_text'][0]:.4f} s (CPU {jb['orjson_text'][1]:.4f}; "
          f"{jb['walk_text'][0] / jb['orjson_text'][0]:.1f}x, goal {GOAL_JSON_S} s, ratio "
          f"{jb['orjson_text'][0] / GOAL_JSON_S:.2f}); data: walk {jb['walk_data'][0]:.4f} s, orjson "
          f"{jb['orjson_data'][0]:.4f} s; byte-identical")
    if against:
        print(f"against {against['baseline']} (threads as the CLI), best of {args.repeat}: baseline CPU "
              f"{against['baseline_cpu_s']} s wall {against['baseline_wall_s']} s; this CPU {against['this_cpu_s']} s "
              f"wall {against['this_wall_s']} s ({against['baseline_cpu_speedup']}x less CPU); "
              + ("estimates bit-identical, summaries byte-identical" if against["baseline_identical"]
                 else "RESULTS DIFFER"))
    if "fresh_this_read_cpu_s" in against:
        a = against
        print(f"fresh processes, best of {args.repeat}: read CPU {a['fresh_baseline_read_cpu_s']} -> "
              f"{a['fresh_this_read_cpu_s']} s, estimate+detect+score CPU {a['fresh_baseline_eds_cpu_s']} -> "
              f"{a['fresh_this_eds_cpu_s']} s, together {a['fresh_baseline_read_eds_cpu_s']} -> "
              f"{a['fresh_this_read_eds_cpu_s']} s (load {a['fresh_load_1min']})")
    print(f"  load average (1 min) {load_before[0]:.2f} before, {load[0]:.2f} after, on {os.cpu_count()} CPUs")
    print(json.dumps({
        "bench": "compute", "samples": len(samples), "observers": list(OBSERVERS), "repeat": args.repeat,
        "serial_wall_s": round(sw, 3), "serial_cpu_s": round(sc, 3), "threads_wall_s": round(tw, 3),
        "threads_cpu_s": round(tc, 3), "wall_speedup": round(sw / tw, 3), "cpu_ratio": round(tc / sc, 3),
        "serial_runs": [[round(w, 3), round(c, 3)] for w, c in runs[False]],
        "threads_runs": [[round(w, 3), round(c, 3)] for w, c in runs[True]],
        "goal_compute_cpu_s": GOAL_COMPUTE_CPU_S, "compute_cpu_ratio_to_goal": round(tc / GOAL_COMPUTE_CPU_S, 3),
        "json_text_walk_s": round(jb["walk_text"][0], 4), "json_text_orjson_s": round(jb["orjson_text"][0], 4),
        "json_text_speedup": round(jb["walk_text"][0] / jb["orjson_text"][0], 2),
        "json_data_walk_s": round(jb["walk_data"][0], 4), "json_data_orjson_s": round(jb["orjson_data"][0], 4),
        "goal_json_s": GOAL_JSON_S, "json_ratio_to_goal": round(jb["orjson_text"][0] / GOAL_JSON_S, 3),
        "identical": True, "cpus": os.cpu_count(), "load_1min_before": round(load_before[0], 2),
        "load_1min": round(load[0], 2), **against}))
    return 0 if against.get("baseline_identical", True) else 1


if __name__ == "__main__":
    raise SystemExit(main())
