"""Benchmark: the minor page faults (and kernel CPU) of ``fto-fmi analyze`` of a 10^6-sample MCAP, this tree
against a baseline revision (default: where this branch left ``main``), side by side.

Each run is a child ``fto-fmi analyze LOG --observer fto,eso,gmo --out OUT [--no-plots]`` whose resource
use is read with ``os.wait4`` (the child and the processes it waited for, e.g. the forked figure writer):
minor page faults, user and system CPU, peak RSS (the largest process), and the wall time with the load
average beside it. The two sides alternate (this, baseline, this, ...) ``--repeat`` times, so a change of
load hits both alike; the medians are compared. The baseline runs the revision's ``fto_fmi`` exported with
``git archive`` (this tree's compiled observer core copied in: the C sources must be the same) on this
tree's interpreter and packages.

Every run's outputs are hashed (SHA-256 of each file of the output folder, except the figures and the
HTML report whose bytes hold the matplotlib version and times); both sides' hashes must be the same files
with the same bytes, else the benchmark fails.

``--mmap-threshold`` / ``--trim-threshold`` (bytes) run this tree's side with glibc's thresholds set so
instead of :mod:`fto_fmi.analysis.memory`'s (its constants patched in the child before the CLI starts):
how many faults a threshold removes, and what it costs in peak RSS, measured on both sides.

The last line of output is one JSON object.

    .venv/bin/python tools/bench_page_faults.py [--samples 1000000] [--repeat 3] [--plots] [--log FILE]
        [--baseline REV] [--mmap-threshold BYTES] [--trim-threshold BYTES]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_logs import export_package, make_sample_log

ROOT = Path(__file__).resolve().parents[1]
OBSERVERS = "fto,eso,gmo"
#: output files whose bytes are not compared (figures, the HTML report)
UNCOMPARED = (".png", ".svg", ".pdf", ".html")


def _merge_base() -> str:
    """The commit where this branch left main (HEAD itself when main is not known)."""
    got = subprocess.run(["git", "-C", str(ROOT), "merge-base", "HEAD", "main"], capture_output=True, text=True)
    return got.stdout.strip() or "HEAD"


def _baseline_tree(rev: str, dest: Path) -> Path:
    """``fto_fmi`` at ``rev`` under ``dest`` with this tree's compiled core (refused when the C differs)."""
    same = subprocess.run(["git", "-C", str(ROOT), "diff", "--quiet", rev, "--", "fmu/src"], check=False)
    if same.returncode != 0:
        raise SystemExit(f"bench_page_faults: fmu/src differs from {rev}; the compiled core cannot be shared")
    export_package(rev, dest, with_core=True)
    for lib in (ROOT / "fto_fmi").glob("_fto_step*"):
        shutil.copy2(lib, dest / "fto_fmi" / lib.name)
    return dest


def _hashes(out: Path) -> dict[str, str]:
    """SHA-256 of every compared output file under ``out`` (relative path → hex digest)."""
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file() and p.suffix not in UNCOMPARED}


def _run(log: Path, out: Path, tree: Path | None, plots: bool, allocator: dict[str, int] | None = None
         ) -> dict[str, float]:
    """One child run: faults, user/sys CPU s, peak RSS MB, wall s, load (1 min) before it; ``allocator``:
    :mod:`fto_fmi.analysis.memory` constants (name → bytes) set in the child first."""
    patch = "".join(f"m.{name} = {value}; " for name, value in (allocator or {}).items())
    code = ("import sys; import fto_fmi.analysis.memory as m; " + patch +
            "from fto_fmi.cli import main; sys.exit(main())")
    cmd = [sys.executable, "-c", code, "analyze", str(log), "--observer", OBSERVERS, "--out", str(out)]
    if not plots:
        cmd.append("--no-plots")
    env = dict(os.environ)
    if tree is not None:  # the baseline's package first on the path (before this tree's editable install)
        env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [env.get("PYTHONPATH")])])
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=str(out.parent))
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench_page_faults: analyze failed: {err.strip()[-400:]}")
    return {"minor_faults": float(usage.ru_minflt), "user_s": usage.ru_utime, "sys_s": usage.ru_stime,
            "max_rss_mb": usage.ru_maxrss / 1024, "wall_s": wall, "load": load}


def _median(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main(argv: list[str] | None = None) -> int:
    """Make the log, alternate the two sides, check the outputs' bytes, print the figures and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the generated log")
    ap.add_argument("--repeat", type=int, default=3, help="runs per side (alternating)")
    ap.add_argument("--plots", action="store_true", help="with the figures (default: --no-plots)")
    ap.add_argument("--log", type=Path, help="use this MCAP instead of generating one")
    ap.add_argument("--baseline", help="git revision of the baseline (default: merge-base of HEAD and main)")
    ap.add_argument("--mmap-threshold", type=int, help="this side: glibc's mmap threshold, bytes")
    ap.add_argument("--trim-threshold", type=int, help="this side: glibc's trim threshold, bytes")
    args = ap.parse_args(argv)
    allocator = {name: value for name, value in (("MMAP_THRESHOLD", args.mmap_threshold),
                                                 ("TRIM_THRESHOLD", args.trim_threshold)) if value is not None}
    if args.repeat < 1 or args.samples < 10:
        ap.error("--repeat must be >= 1 and --samples >= 10")
    rev = args.baseline or _merge_base()
    work = Path(tempfile.mkdtemp(prefix="bench_page_faults."))
    try:
        log = args.log or make_sample_log(args.samples, work / "long.mcap")
        base_tree = _baseline_tree(rev, work / "baseline")
        sides: dict[str, list[dict[str, float]]] = {"this": [], "baseline": []}
        digests: dict[str, dict[str, str]] = {}
        for k in range(args.repeat):
            for side, tree in (("this", None), ("baseline", base_tree)) if k % 2 == 0 else (
                    ("baseline", base_tree), ("this", None)):
                out = work / "out"
                shutil.rmtree(out, ignore_errors=True)
                sides[side].append(_run(log, out, tree, args.plots, allocator if tree is None else None))
                got = _hashes(out)
                if digests.setdefault(side, got) != got:
                    raise SystemExit(f"bench_page_faults: {side}'s outputs differ between its own runs")
                r = sides[side][-1]
                print(f"  {side:<8s} run {k + 1}: {r['minor_faults']:8.0f} minor faults, user {r['user_s']:.2f} s, "
                      f"sys {r['sys_s']:.2f} s, max RSS {r['max_rss_mb']:.0f} MB, wall {r['wall_s']:.2f} s "
                      f"(load {r['load']:.2f})")
        differ = sorted(set(digests["this"].items()) ^ set(digests["baseline"].items()))
        identical = not differ
        this, base = _median(sides["this"]), _median(sides["baseline"])
        what = "with plots" if args.plots else "--no-plots"
        setting = f"; this side's allocator {allocator}" if allocator else ""
        print(f"fto-fmi analyze ({OBSERVERS}, {what}) of {log.name}, medians of {args.repeat} (baseline {rev[:9]}"
              f"{setting}):")
        for key, unit in (("minor_faults", ""), ("user_s", " s"), ("sys_s", " s"), ("max_rss_mb", " MB"),
                          ("wall_s", " s")):
            ratio = this[key] / base[key] if base[key] else float("nan")
            print(f"  {key:<13s} this {this[key]:10.2f}{unit}  baseline {base[key]:10.2f}{unit}  ratio {ratio:.3f}")
        print(f"  outputs byte-identical ({len(digests['this'])} files, figures and HTML not compared): {identical}"
              + ("" if identical else f"; differ: {sorted({name for name, _ in differ})}"))
        print(json.dumps({"bench": "page_faults", "plots": args.plots, "repeat": args.repeat, "baseline": rev,
                          "allocator": allocator,
                          "this": this, "baseline_figures": base, "identical_outputs": identical,
                          "fault_ratio": this["minor_faults"] / base["minor_faults"],
                          "sys_ratio": this["sys_s"] / base["sys_s"] if base["sys_s"] else None,
                          "rss_ratio": this["max_rss_mb"] / base["max_rss_mb"],
                          "load_end": os.getloadavg()[0], "cpus": os.cpu_count()}))
        return 0 if identical else 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
