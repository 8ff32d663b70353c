"""Benchmark: end-to-end ``fto-fmi analyze`` (FTO, ESO, GMO) of a 10^6-sample 2-DOF MCAP; goal <= 2.2 s, <= 350 MB.

The goal is issue 15's: 3x faster than the 6.6 s measured on this machine before it (read 0.87, estimate +
detect + score 1.05, CSV + Parquet 1.22, plots 1.44, overlay 1.21 s); the old path is not kept, so the
speed-up is printed against that baseline figure, with the machine's load beside it.

1. Makes the log (not timed) with ``tools/make_sample_logs.py --samples N --out TMP/long.mcap`` (the paper
   motion forth and back at 1 kHz, JointState + ground truth), unless ``--log`` names one.
2. Runs ``fto-fmi analyze LOG --observer fto,eso,gmo --out TMP/out`` in a child process ``--repeat`` times
   (every output: CSV, Parquet, plots, overlay) and reports the best wall time and the largest peak RSS
   (``os.wait4``), each as a ratio to its goal, and the peak of the RSS summed over the process and any
   children (sampled every 20 ms; shared pages counted in each, so an upper bound), and the CPU time
   (user + sys of the child and the processes it waited for, ``os.wait4``) with the load average before and
   after: on a loaded machine the wall time says little, the CPU time still compares runs.
3. In this process, times the stages one by one (read, estimate + detect + score, matplotlib's import
   — which the CLI does in a thread while it reads —, tables, plots, overlay) so the total can be
   attributed to its owners.

4. With ``--baseline REV``: the same child runs of the package at that git revision (exported beside this
   tree, its own C core compiled from its sources), alternating with this tree's run by run, and the ratios
   of their best CPU and wall times and peak RSS: on a loaded machine the figures of one run say little,
   the ratio of two sides run turn about still does.

The last line of output is one JSON object.

    .venv/bin/python tools/bench_analyze.py [--samples 1000000] [--repeat 2] [--log FILE] [--keep DIR]
                                            [--baseline REV]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from bench_logs import build_core_at, export_package, make_sample_log, ratio

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 2.2
GOAL_BYTES = 350 * 10**6
#: s, the same benchmark before issue 15 (every output, idle machine)
BASELINE_S = 6.6
OBSERVERS = "fto,eso,gmo"


def _tree_rss(pid: int) -> int:
    """Resident bytes of a process and all its descendants now (shared pages counted in each: an upper
    bound), 0 once it is gone."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as fh:
                total += next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmRSS"))
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    todo += [int(c) for c in fh.read().split()]
        except (OSError, StopIteration, ValueError):
            continue
    return total


def _sample_tree(pid: int, peak: list[int], stop: threading.Event) -> None:
    while not stop.is_set():
        peak[0] = max(peak[0], _tree_rss(pid))
        stop.wait(0.02)


#: ``fto-fmi`` of the package unpacked in the folder argv[1] (not this tree's editable install, whose import
#: hook would find this tree first), with the rest of argv as its arguments.
BASELINE_CLI = """
import sys
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f)]
sys.path.insert(0, sys.argv[1])
import fto_fmi
assert fto_fmi.__file__.startswith(sys.argv[1]), fto_fmi.__file__
from fto_fmi.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _baseline_tree(rev: str, work: Path) -> Path:
    """The package at ``rev`` unpacked under ``work/baseline`` with its own core compiled beside it."""
    tree = export_package(rev, work / "baseline")
    build_core_at(rev, tree / "fto_fmi" / f"_fto_core{sysconfig.get_config_var('EXT_SUFFIX')}", work)
    return tree


def _run_child(log: Path, out: Path, baseline: Path | None = None) -> tuple[float, int, int, float]:
    """Wall time (s), peak RSS of the process (bytes, ``wait4``), the sampled peak of the sum over the
    process and its children, and the CPU time (user + sys, s, of the process and the children it waited
    for) of one ``fto-fmi analyze`` run (``baseline``: of the package unpacked there)."""
    args = ["analyze", str(log), "--observer", OBSERVERS, "--out", str(out)]
    cmd = ([str(Path(sys.executable).with_name("fto-fmi")), *args] if baseline is None
           else [sys.executable, "-c", BASELINE_CLI, str(baseline), *args])
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak, stop = [0], threading.Event()
    sampler = threading.Thread(target=_sample_tree, args=(proc.pid, peak, stop), daemon=True)
    sampler.start()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    stop.set()
    sampler.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise SystemExit(f"bench_analyze: fto-fmi analyze failed ({proc.returncode}): {err.strip()}")
    return wall, int(usage.ru_maxrss) * 1024, peak[0], float(usage.ru_utime + usage.ru_stime)


def _cpu() -> float:
    """CPU seconds (user + sys) of this process and the children it has waited for."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _stages(log: Path, out: Path) -> tuple[dict[str, float], dict[str, float], int]:
    """Wall and CPU seconds per stage of one analysis, run in this process, one after the other (the CLI
    overlaps the sinks), and the samples."""
    from fto_fmi import analysis as an
    from fto_fmi.analysis.fleet import write_fleet
    from fto_fmi.analysis.sinks import SINKS, LogJob, sink_module
    from fto_fmi.analysis.store import OutputRoot
    from fto_fmi.report import write_report

    opts = an.AnalyzeOptions(observers=tuple(o.upper() for o in OBSERVERS.split(",")))
    folder = out / "long"
    folder.mkdir(parents=True, exist_ok=True)
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}

    def timed(name: str, func: Callable[[], object]) -> object:
        t, c = time.perf_counter(), _cpu()
        value = func()
        wall[name], cpu[name] = time.perf_counter() - t, _cpu() - c
        return value

    samples = timed("read", lambda: an.read_samples(log, opts))
    result = timed("estimate_detect_score", lambda: an.run_analysis(samples, opts, name="long"))
    job = LogJob(log, log.name, opts)
    # the CLI imports matplotlib in a thread while it reads (figure_preload): timed apart, not in the first figure
    timed("import_matplotlib", _import_figures)
    for name in SINKS:
        timed(name, lambda: sink_module(name).write(result, folder, job))  # noqa: B023 - called at once
    timed("report", lambda: write_report(folder, result.summary.to_dict(), []))  # type: ignore[attr-defined]
    (folder / "summary.json").write_text(result.summary.to_json(), "utf-8")  # type: ignore[attr-defined]
    timed("fleet", lambda: write_fleet(OutputRoot(str(out)), [result.summary], plots=True))  # type: ignore[attr-defined]
    return wall, cpu, len(samples)  # type: ignore[arg-type]


def _import_figures() -> None:
    from fto_fmi.analysis import figure_preload

    figure_preload.start()
    figure_preload.wait()


def _sinks_overlapped(log: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of every sink at once as the CLI runs them (figures in a forked child, the
    others in threads) on a fresh analysis."""
    from fto_fmi import analysis as an
    from fto_fmi.analysis.sinks import LogJob, write_all

    opts = an.AnalyzeOptions(observers=tuple(o.upper() for o in OBSERVERS.split(",")))
    out.mkdir(parents=True, exist_ok=True)
    result = an.run_analysis(an.read_samples(log, opts), opts)
    t, c = time.perf_counter(), _cpu()
    write_all(result, out, LogJob(log, log.name, opts), threads=True)
    return time.perf_counter() - t, _cpu() - c


def main(argv: list[str] | None = None) -> int:
    """Make the log, time the child runs and the stages, print the ratios and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=2, help="child runs (best wall time is reported)")
    ap.add_argument("--log", type=Path, help="use this MCAP instead of generating one")
    ap.add_argument("--keep", type=Path, help="keep the log and outputs in this folder")
    ap.add_argument("--no-stages", action="store_true", help="skip the stage-by-stage timing")
    ap.add_argument("--baseline", metavar="REV", help="also run the package at this git revision, turn about")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.samples < 10:
        ap.error("--repeat must be >= 1 and --samples >= 10")
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_analyze."))
    work.mkdir(parents=True, exist_ok=True)
    try:
        log = args.log or work / "long.mcap"
        if args.log is None:
            t = time.perf_counter()
            make_sample_log(args.samples, log)
            print(f"made {log} ({log.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - t:.1f} s")
        base_tree = _baseline_tree(args.baseline, work) if args.baseline else None
        load_before = os.getloadavg()
        runs, base_runs = [], []
        for k in range(args.repeat):
            if base_tree is not None and k % 2 == 0:
                base_runs.append(_run_child(log, work / f"base{k}", base_tree))
            runs.append(_run_child(log, work / f"out{k}"))
            if base_tree is not None and k % 2 == 1:
                base_runs.append(_run_child(log, work / f"base{k}", base_tree))
        load_runs = os.getloadavg()
        wall = min(r[0] for r in runs)
        cpu = min(r[3] for r in runs)
        rss = max(r[1] for r in runs)
        tree = max(r[2] for r in runs)
        stages, stage_cpu, n = (_stages(log, work / "stages") if not args.no_stages
                                else ({}, {}, args.samples))
        overlapped = _sinks_overlapped(log, work / "overlapped") if not args.no_stages else None
        load = os.getloadavg()
        print(f"fto-fmi analyze ({OBSERVERS}) of {n} samples: best wall {wall:.2f} s of {args.repeat} "
              f"(goal {GOAL_S:.1f} s, ratio {wall / GOAL_S:.2f}; {BASELINE_S / wall:.2f}x faster than the "
              f"{BASELINE_S} s before issue 15), peak RSS {rss / 1e6:.0f} MB "
              f"(goal {GOAL_BYTES / 1e6:.0f} MB, ratio {rss / GOAL_BYTES:.2f}); process tree "
              f"{tree / 1e6:.0f} MB")
        print(f"  CPU time (user + sys of the child and its children) best {cpu:.2f} s of "
              f"{', '.join(f'{r[3]:.2f}' for r in runs)}; load average (1 min) {load_before[0]:.2f} before the "
              f"runs, {load_runs[0]:.2f} after, {load[0]:.2f} at the end, on {os.cpu_count()} CPUs")
        against: dict[str, object] = {}
        if base_runs:
            b_wall, b_cpu = min(r[0] for r in base_runs), min(r[3] for r in base_runs)
            b_rss = max(r[1] for r in base_runs)
            against = {"baseline_rev": args.baseline, "baseline_wall_s": round(b_wall, 3),
                       "baseline_cpu_s": round(b_cpu, 3), "baseline_peak_rss_mb": round(b_rss / 1e6, 1),
                       "cpu_ratio_vs_baseline": ratio(b_cpu, cpu), "wall_ratio_vs_baseline": ratio(b_wall, wall),
                       "rss_ratio_vs_baseline": ratio(b_rss, rss)}
            print(f"  against {args.baseline} (turn about, best of {len(base_runs)}): CPU {b_cpu:.2f} -> {cpu:.2f} s "
                  f"({against['cpu_ratio_vs_baseline']}x), wall {b_wall:.2f} -> {wall:.2f} s, peak RSS "
                  f"{b_rss / 1e6:.0f} -> {rss / 1e6:.0f} MB")
        total = sum(stages.values())
        for name, sec in stages.items():
            print(f"  {name:<24s} wall {sec:6.2f} s  {100 * sec / total:5.1f} %   CPU {stage_cpu[name]:6.2f} s")
        sink_names = ("tables", "events", "overview", "plots", "overlay")
        serial_sinks = sum(stages.get(k, 0.0) for k in sink_names)
        serial_cpu = sum(stage_cpu.get(k, 0.0) for k in sink_names)
        if overlapped is not None:
            print(f"  sinks one after the other {serial_sinks:.2f} s (CPU {serial_cpu:.2f} s), side by side as "
                  f"the CLI runs them {overlapped[0]:.2f} s (CPU {overlapped[1]:.2f} s; "
                  f"{serial_sinks / overlapped[0]:.2f}x)")
        result = {"bench": "analyze", "samples": n, "observers": OBSERVERS, "wall_s": round(wall, 3),
                  "wall_runs_s": [round(r[0], 3) for r in runs], "cpu_s": round(cpu, 3),
                  "cpu_runs_s": [round(r[3], 3) for r in runs], "peak_rss_mb": round(rss / 1e6, 1),
                  "goal_s": GOAL_S, "goal_mb": GOAL_BYTES / 1e6, "wall_ratio_to_goal": round(wall / GOAL_S, 3),
                  "rss_ratio_to_goal": round(rss / GOAL_BYTES, 3), "tree_peak_rss_mb": round(tree / 1e6, 1),
                  "tree_rss_ratio_to_goal": round(tree / GOAL_BYTES, 3),
                  "stages_s": {k: round(v, 3) for k, v in stages.items()},
                  "stages_cpu_s": {k: round(v, 3) for k, v in stage_cpu.items()},
                  "sinks_serial_s": round(serial_sinks, 3),
                  "sinks_overlapped_s": None if overlapped is None else round(overlapped[0], 3),
                  "sinks_overlapped_cpu_s": None if overlapped is None else round(overlapped[1], 3),
                  "baseline_s": BASELINE_S, "speedup_vs_baseline": round(BASELINE_S / wall, 3),
                  "cpus": os.cpu_count(), "load_1min_before": round(load_before[0], 2),
                  "load_1min_after_runs": round(load_runs[0], 2), "load_1min": round(load[0], 2),
                  "load_5min": round(load[1], 2), **against}
        print(json.dumps(result))
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
