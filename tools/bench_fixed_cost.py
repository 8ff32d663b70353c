"""Benchmark: what ``fto-fmi analyze LOG --no-plots`` costs beyond its stages (start-up, imports, checksum,
summary, staging and publication, threads, progress) — issue 15's per-log fixed cost.

Measured on main 081b601 at load ~1: a 5 000-sample log 1.0 CPU-s, the 10^6-sample log 7.8 CPU-s, ~2 CPU-s of
it outside the stages ``tools/bench_analyze.py`` times. Both sides run here, in turns:

1. Makes a short log (``--short`` samples) and a long one (``--samples``) with
   ``tools/make_sample_logs.py`` (not timed), or takes ``--log`` as the long one; exports the package at
   ``--baseline`` (default 081b601, this tree's compiled core copied in) and compiles both sides' bytecode
   (what ``make`` does at install; without it, under ``PYTHONDONTWRITEBYTECODE``, every run compiles the
   package's ~70 modules anew — that cost is measured apart, on the baseline's uncompiled copy).
2. Runs ``fto-fmi analyze LOG --observer fto,eso,gmo --no-plots -q`` of each side in a child process,
   the sides alternating, ``--repeat`` times per log, and keeps each side's least CPU time (user + sys of
   the child and its children, ``os.wait4``) with its wall time and minor page faults; a bare interpreter
   (``python -c pass``) the same way.
3. In this process, times the stages of the long log one after the other (read, estimate + detect +
   score, tables, events, overlay, report, summary.json) as bench_analyze does (code both sides share):
   a side's CLI CPU minus their sum is its cost outside the stages.

Prints the ratios (this / baseline) and, last, one JSON object.

    .venv/bin/python tools/bench_fixed_cost.py [--samples 1000000] [--short 5000] [--repeat 2] [--log FILE]
        [--baseline REV]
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
from collections.abc import Callable
from pathlib import Path

from bench_logs import export_package, make_sample_log

ROOT = Path(__file__).resolve().parents[1]
OBSERVERS = "fto,eso,gmo"
#: the revision timed against (main before this work)
BASELINE = "081b601"
#: a side's command line interface, run as ``python -c CLI analyze ...`` with the side's package first on the path
CLI = "import sys; from fto_fmi.cli import main; sys.argv[0] = 'fto-fmi'; sys.exit(main())"


def _run(cmd: list[str], src: Path | None = None) -> tuple[float, float, int]:
    """Wall (s), CPU (user + sys of the process and its children, s) and minor page faults of one run;
    ``src``: the folder whose ``fto_fmi`` the child imports (None: this tree's)."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=str(src or ROOT))
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench_fixed_cost: {' '.join(cmd[:3])} failed: {err.strip()}")
    return wall, float(usage.ru_utime + usage.ru_stime), int(usage.ru_minflt)


def _least(runs: list[tuple[float, float, int]]) -> tuple[float, float, int]:
    """The run of least CPU time."""
    return min(runs, key=lambda r: r[1])


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def _stages(log: Path, out: Path) -> dict[str, float]:
    """CPU seconds per stage of the long log, in this process, one after the other (as bench_analyze)."""
    from fto_fmi import analysis as an
    from fto_fmi.analysis.sinks import SINKS, LogJob, sink_module
    from fto_fmi.report import write_report

    opts = an.AnalyzeOptions(observers=tuple(o.upper() for o in OBSERVERS.split(",")), plots=False)
    folder = out / "long"
    folder.mkdir(parents=True, exist_ok=True)
    cpu: dict[str, float] = {}

    def timed(name: str, func: Callable[[], object]) -> object:
        c = _cpu()
        value = func()
        cpu[name] = _cpu() - c
        return value

    samples = timed("read", lambda: an.read_samples(log, opts))
    result = timed("estimate_detect_score", lambda: an.run_analysis(samples, opts, name="long"))
    job = LogJob(log, log.name, opts)
    for name in SINKS:
        if sink_module(name).wanted(opts):
            timed(name, lambda: sink_module(name).write(result, folder, job))  # noqa: B023 - called at once
    timed("report", lambda: write_report(folder, result.summary.to_dict(), []))  # type: ignore[attr-defined]
    timed("summary", lambda: (folder / "summary.json").write_text(result.summary.to_json(), "utf-8"))  # type: ignore[attr-defined]
    return cpu


def main(argv: list[str] | None = None) -> int:
    """Make the logs, time the children and the stages, print the ratios and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the long log")
    ap.add_argument("--short", type=int, default=5_000, help="samples of the short log")
    ap.add_argument("--repeat", type=int, default=2, help="child runs per command (least CPU kept)")
    ap.add_argument("--log", type=Path, help="use this MCAP as the long log instead of generating one")
    ap.add_argument("--baseline", default=BASELINE, help="git revision timed against (default %(default)s)")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.samples < 1000 or args.short < 1000:
        ap.error("--repeat must be >= 1, --samples and --short >= 1000")
    work = Path(tempfile.mkdtemp(prefix="bench_fixed_cost."))
    try:
        short = work / "short.mcap"
        make_sample_log(args.short, short)
        long = args.log or work / "long.mcap"
        if args.log is None:
            make_sample_log(args.samples, long)
        py = sys.executable
        uncompiled = export_package(args.baseline, work / "uncompiled", with_core=True)
        base = export_package(args.baseline, work / "baseline", with_core=True)
        for tree in (base / "fto_fmi", ROOT / "fto_fmi"):
            subprocess.run([py, "-m", "compileall", "-q", str(tree)], check=True, stdout=subprocess.DEVNULL)
        sides = {"baseline": base, "this": None}
        load_before = os.getloadavg()
        bare = _least([_run([py, "-c", "pass"]) for _ in range(args.repeat)])
        runs: dict[tuple[str, str], list[tuple[float, float, int]]] = {}
        for k in range(args.repeat):
            for side in (("baseline", "this") if k % 2 == 0 else ("this", "baseline")):
                for name, log in (("short", short), ("long", long)):
                    out = work / f"out-{side}-{name}"
                    runs.setdefault((side, name), []).append(
                        _run([py, "-c", CLI, "analyze", str(log), "--observer", OBSERVERS, "--out", str(out),
                              "--no-plots", "-q"], sides[side]))
                    shutil.rmtree(out, ignore_errors=True)
        no_pyc = _least([_run([py, "-B", "-c", CLI, "analyze", str(short), "--observer", OBSERVERS, "--out",
                               str(work / "out-uncompiled"), "--no-plots", "-q"], uncompiled)
                         for _ in range(args.repeat)])
        load_runs = os.getloadavg()
        best = {key: _least(r) for key, r in runs.items()}
        stages = _stages(long, work / "stages")
        load = os.getloadavg()
        stage_sum = sum(stages.values())
        outside = {side: best[(side, "long")][1] - stage_sum for side in sides}

        def ratio(a: float, b: float) -> float:
            return a / b if b > 0 else float("nan")

        for name, n in (("short", args.short), ("long", args.samples)):
            b, t = best[("baseline", name)], best[("this", name)]
            print(f"fto-fmi analyze --no-plots ({OBSERVERS}) of {n} samples: CPU {t[1]:.2f} s, baseline "
                  f"{args.baseline} {b[1]:.2f} s (ratio {ratio(t[1], b[1]):.2f}); wall {t[0]:.2f} s vs {b[0]:.2f} s; "
                  f"minor page faults {t[2]} vs {b[2]}")
        print(f"  outside the stages (CLI CPU - stages' CPU {stage_sum:.2f} s in this process): "
              f"{outside['this']:.2f} s, "
              f"baseline {outside['baseline']:.2f} s (ratio {ratio(outside['this'], outside['baseline']):.2f}); a "
              f"bare interpreter {bare[1]:.2f} s; the baseline short log without compiled bytecode "
              f"{no_pyc[1]:.2f} s (+{no_pyc[1] - best[('baseline', 'short')][1]:.2f} s compiling)")
        for name, sec in stages.items():
            print(f"  {name:<24s} CPU {sec:6.2f} s")
        print(f"  load average (1 min) {load_before[0]:.2f} before, {load_runs[0]:.2f} after the children, "
              f"{load[0]:.2f} at the end, on {os.cpu_count()} CPUs")
        print(json.dumps({
            "bench": "fixed_cost", "observers": OBSERVERS, "baseline": args.baseline, "repeat": args.repeat,
            "short_samples": args.short, "long_samples": args.samples,
            **{f"{side}_{name}_{what}": (round(best[(side, name)][i], 3) if i < 2 else best[(side, name)][i])
               for side in sides for name in ("short", "long")
               for i, what in enumerate(("wall_s", "cpu_s", "minor_faults"))},
            "short_cpu_ratio": round(ratio(best[("this", "short")][1], best[("baseline", "short")][1]), 3),
            "long_cpu_ratio": round(ratio(best[("this", "long")][1], best[("baseline", "long")][1]), 3),
            "stages_cpu_s": {k: round(v, 3) for k, v in stages.items()}, "stages_sum_cpu_s": round(stage_sum, 3),
            "this_outside_stages_cpu_s": round(outside["this"], 3),
            "baseline_outside_stages_cpu_s": round(outside["baseline"], 3),
            "outside_cpu_ratio": round(ratio(outside["this"], outside["baseline"]), 3),
            "interpreter_cpu_s": round(bare[1], 3), "baseline_short_uncompiled_cpu_s": round(no_pyc[1], 3),
            "cpus": os.cpu_count(), "load_1min_before": round(load_before[0], 2),
            "load_1min_after_runs": round(load_runs[0], 2), "load_1min": round(load[0], 2)}))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
