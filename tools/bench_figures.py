"""Benchmark: the CPU the figures of one analysed log cost (issue 15), this tree against an earlier revision.

For a short (5 000 samples) and a long (10^6 samples) 2-DOF sample log, analysed once here (FTO, ESO, GMO):

1. In this process, CPU seconds (user + sys, ``time.process_time``) and wall seconds of each figure a log
   gets — ``overview.png``, ``joint1.png`` and ``joint2.png`` (the second reuses the first's figure, as in
   the CLI's child that draws them), ``fleet.png`` — drawn by this tree's ``fto_fmi`` and by the package of
   ``--rev`` (default: main before this work, exported with ``git archive`` as ``fto_fmi_base``), one
   after the other, ``--repeat`` times (the best run of each is kept); both use the one matplotlib import.
   Caches a figure leaves behind (kept figures, this tree's text caches) are forgotten before each side's
   figures; matplotlib's own (fonts found, text metrics) stay warm for both.
2. "fresh": the same figures as the CLI draws them, each group in a process of its own forked from this one
   after matplotlib was imported (so with nothing of the figures warm): the overview in one, joint1 and
   joint2 in another, fleet.png in a third — the CPU of each figure measured in its child.
3. In child processes, the CPU of importing the figures' matplotlib as each side's ``analyze`` does it.
4. ``fto-fmi analyze SHORT --observer fto,eso,gmo`` with and without ``--no-plots`` run by each side as a
   child process (best wall and CPU of ``--repeat``, the CPU including the forked figure child's).

Prints the load average beside the times (2 shared cores: compare CPU, not wall) and ends with one JSON line.

    .venv/bin/python tools/bench_figures.py [--repeat 3] [--rev 081b601] [--long-samples 1000000]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from bench_logs import export_package, make_sample_log

ROOT = Path(__file__).resolve().parents[1]
BASE_REV = "081b601"
BASE_NAME = "fto_fmi_base"
OBSERVERS = ("FTO", "ESO", "GMO")
#: the import as ``analyze`` does it (fto_fmi.analysis.figure_preload, in each side's version; the package
#: itself imported before the clock starts)
IMPORT_CODE = ("import time, numpy; from fto_fmi.analysis import figure_preload; c = time.process_time(); "
               "figure_preload.start(); figure_preload.wait(); print(time.process_time() - c)")


def _timed(fn: Callable[[], object]) -> tuple[float, float]:
    """(CPU s, wall s) of ``fn()``."""
    c, w = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - c, time.perf_counter() - w


def _forget(pkg: ModuleType) -> None:
    """Forget the figures the package keeps between figures (as a fresh CLI child has none)."""
    importlib.import_module(f"{pkg.__name__}.plots").forget_figures()


def _figure_calls(pkg: ModuleType, fleet: ModuleType, analysis: Any, rows: dict,
                  out: Path) -> dict[str, Callable[[], object]]:
    """Each figure of one log as the CLI draws it, by the package ``pkg`` (its ``plots`` module) into
    ``out``, in the CLI's order (overview, the joints, fleet)."""
    plots = importlib.import_module(f"{pkg.__name__}.plots")
    s = analysis.samples
    first = next(iter(analysis.detections))
    det = analysis.detections[first]
    calls: dict[str, Callable[[], object]] = {"overview": lambda: plots.overview_figure(
        out / "overview.png", s.t, s.joint_names, analysis.estimates.tau_ext[first], first, s.tau_ext_ref,
        det.thresholds, det.events, title="log — every joint")}
    for j, name in enumerate(s.joint_names):
        calls[name] = (lambda j=j, name=name: plots.joint_figure(  # type: ignore[misc]
            out / f"{name}.png", s.t, j, name, analysis.estimates.tau_ext, s.tau_ext_ref, det.thresholds,
            det.events, title=f"log — {name}"))
    calls["fleet"] = lambda: fleet.fleet_figure(rows)
    return calls


def _figures(pkg: ModuleType, fleet: ModuleType, analysis: Any, rows: dict,
             out: Path) -> dict[str, tuple[float, float]]:
    """CPU and wall s of each figure of one log drawn by the package ``pkg`` in this process, after
    forgetting what its figures keep (:func:`_forget`)."""
    _forget(pkg)
    return {name: _timed(call) for name, call in _figure_calls(pkg, fleet, analysis, rows, out).items()}


def _in_child(calls: list[tuple[str, Callable[[], object]]]) -> dict[str, tuple[float, float]]:
    """CPU and wall s of each call, made one after the other in a child forked from this process."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: time the calls, send the times, leave without cleaning up the parent's state
        code = 0
        try:
            os.close(read)
            times = {name: _timed(call) for name, call in calls}
            os.write(write, json.dumps(times).encode())
        except BaseException:  # noqa: BLE001 - the parent sees the status
            code = 1
        finally:
            os._exit(code)
    os.close(write)
    with os.fdopen(read, "rb") as fh:
        data = fh.read()
    _, status = os.waitpid(pid, 0)
    if status != 0 or not data:
        raise RuntimeError(f"a figure child failed (status {status})")
    return {k: (v[0], v[1]) for k, v in json.loads(data).items()}


def _fresh_figures(pkg: ModuleType, fleet: ModuleType, analysis: Any, rows: dict,
                   out: Path) -> dict[str, tuple[float, float]]:
    """CPU and wall s of each figure drawn as the CLI draws them: the overview in a child of its own, the
    joint figures in another (joint2 on joint1's figure), fleet.png in a third, each forked from this
    process with what the package's figures keep forgotten."""
    _forget(pkg)
    calls = _figure_calls(pkg, fleet, analysis, rows, out)
    joints = [(name, call) for name, call in calls.items() if name not in ("overview", "fleet")]
    times: dict[str, tuple[float, float]] = {}
    for group in ([("overview", calls["overview"])], joints, [("fleet", calls["fleet"])]):
        times.update(_in_child(group))
    return times


def _import_cpu(env: dict[str, str], cwd: Path) -> float:
    """CPU s of importing the figures' matplotlib in a fresh child, as ``analyze`` does it."""
    out = subprocess.run([sys.executable, "-c", IMPORT_CODE], env=env, check=True, capture_output=True, text=True,
                         cwd=cwd)
    return float(out.stdout.strip().splitlines()[-1])


def _cli(log: Path, out: Path, env: dict[str, str], plots: bool) -> tuple[float, float]:
    """(wall s, CPU s of the child and its waited-for children) of one ``fto-fmi analyze`` run."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main(sys.argv[1:]))",
           "analyze", str(log), "--observer", ",".join(o.lower() for o in OBSERVERS), "--out", str(out)]
    if not plots:
        cmd.append("--no-plots")
    t = time.perf_counter()
    # run from the output's folder: not this tree, whose fto_fmi a child's sys.path[0] ('') would find first
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=out.parent)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if status != 0:
        raise RuntimeError(f"analyze failed with status {status}")
    return wall, usage.ru_utime + usage.ru_stime


def main(argv: list[str] | None = None) -> int:
    """Make the logs, time both sides, print the ratios and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each side (the best is kept)")
    ap.add_argument("--rev", default=BASE_REV, help="the revision to compare with")
    ap.add_argument("--short-samples", type=int, default=5000)
    ap.add_argument("--long-samples", type=int, default=1_000_000, help="0: no long log")
    ap.add_argument("--no-cli", action="store_true", help="skip the CLI runs")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench_figures."))
    try:
        export_package(args.rev, work / "base_as", name=BASE_NAME, with_core=True)
        export_package(args.rev, work / "base_cli", with_core=True)
        sys.path.insert(0, str(work / "base_as"))
        import fto_fmi
        from fto_fmi import analysis as an
        from fto_fmi.analysis import fleet as this_fleet
        base = importlib.import_module(BASE_NAME)
        base_fleet = importlib.import_module(f"{BASE_NAME}.analysis.fleet")
        env_this = dict(os.environ)
        env_base = dict(os.environ, PYTHONPATH=str(work / "base_cli"))
        runs: dict[str, list[float]] = {"base": [], "this": []}
        for _ in range(args.repeat):  # alternately, so both meet the same load
            for side, env in (("base", env_base), ("this", env_this)):
                runs[side].append(_import_cpu(env, work))
        import_cpu = {side: min(v) for side, v in runs.items()}
        import matplotlib.backends.backend_agg  # noqa: F401 - both sides' figures share this import
        import matplotlib.figure  # noqa: F401

        logs = {"short": args.short_samples, "long": args.long_samples}
        figures: dict[str, dict[str, dict[str, list[float]]]] = {}
        for kind, n in logs.items():
            if n <= 0:
                continue
            log = make_sample_log(n, work / f"{kind}.mcap")
            opts = an.AnalyzeOptions(observers=OBSERVERS)
            analysis = an.run_analysis(an.read_samples(log, opts), opts, name=kind)
            rows = this_fleet.fleet_rows([analysis.summary])
            for how, draw in (("", _figures), ("fresh ", _fresh_figures)):
                best: dict[str, dict[str, list[float]]] = {"base": {}, "this": {}}
                for _ in range(args.repeat):
                    for side, pkg, fleet in (("base", base, base_fleet), ("this", fto_fmi, this_fleet)):
                        out = work / f"{kind}-{side}"
                        out.mkdir(exist_ok=True)
                        for fig, (cpu, wall) in draw(pkg, fleet, analysis, rows, out).items():
                            old = best[side].get(fig)
                            if old is None or cpu < old[0]:
                                best[side][fig] = [cpu, wall]
                figures[f"{how}{kind}"] = best
        cli: dict[str, dict[str, list[float]]] = {}
        if not args.no_cli:
            short = work / "short.mcap"
            for side, env in (("base", env_base), ("this", env_this)):
                for plots in (False, True):
                    runs = [_cli(short, work / f"cli-{side}", env, plots) for _ in range(args.repeat)]
                    cli[f"{side}{'' if plots else '_no_plots'}"] = [min(r[0] for r in runs), min(r[1] for r in runs)]
        load = os.getloadavg()
        result: dict[str, Any] = {"bench": "figures", "rev": args.rev, "repeat": args.repeat,
                                  "import_cpu_s": {k: round(v, 3) for k, v in import_cpu.items()}}
        print(f"matplotlib import CPU: base {import_cpu['base']:.3f} s, this {import_cpu['this']:.3f} s "
              f"({import_cpu['base'] / import_cpu['this']:.2f}x)")
        for kind, best in figures.items():
            tot = {side: sum(v[0] for v in best[side].values()) for side in best}
            samples = logs[kind.removeprefix("fresh ")]
            where = ("each group in a fresh forked process, as the CLI draws them" if kind.startswith("fresh")
                     else "in this process")
            print(f"{kind} log ({samples} samples, {where}): CPU s per figure, base -> this")
            for fig in best["base"]:
                b, t = best["base"][fig], best["this"][fig]
                print(f"  {fig:<10s} {b[0]:6.3f} -> {t[0]:6.3f}  ({b[0] / max(t[0], 1e-9):.2f}x; wall "
                      f"{b[1]:.3f} -> {t[1]:.3f})")
            with_import = {s: tot[s] + import_cpu[s] for s in tot}
            print(f"  all figures {tot['base']:.3f} -> {tot['this']:.3f} s ({tot['base'] / tot['this']:.2f}x); with "
                  f"the import {with_import['base']:.3f} -> {with_import['this']:.3f} s "
                  f"({with_import['base'] / with_import['this']:.2f}x)")
            result[kind.replace(" ", "_")] = {"samples": samples,
                            "figures_cpu_s": {s: {f: round(v[0], 3) for f, v in best[s].items()} for s in best},
                            "figures_wall_s": {s: {f: round(v[1], 3) for f, v in best[s].items()} for s in best},
                            "total_cpu_s": {s: round(v, 3) for s, v in tot.items()},
                            "total_with_import_cpu_s": {s: round(v, 3) for s, v in with_import.items()},
                            "ratio_with_import": round(with_import["base"] / with_import["this"], 3)}
        if cli:
            print(f"fto-fmi analyze of the short log: best wall / CPU s of {args.repeat}")
            for k, (wall, cpu) in cli.items():
                print(f"  {k:<16s} wall {wall:5.2f}  CPU {cpu:5.2f}")
            fig_cpu = {s: cli[s][1] - cli[f"{s}_no_plots"][1] for s in ("base", "this")}
            print(f"  the figures' share: CPU {fig_cpu['base']:.2f} -> {fig_cpu['this']:.2f} s")
            result["cli_short"] = {k: {"wall_s": round(v[0], 3), "cpu_s": round(v[1], 3)} for k, v in cli.items()}
            result["cli_short_figures_cpu_s"] = {k: round(v, 3) for k, v in fig_cpu.items()}
        print(f"load average {load[0]:.2f} (1 min), {load[1]:.2f} (5 min) on {os.cpu_count()} CPUs")
        result.update({"load_1min": round(load[0], 2), "load_5min": round(load[1], 2), "cpus": os.cpu_count()})
        print(json.dumps(result))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
