#!/usr/bin/env python3
"""Benchmark the test suite: run it (or a named subset) as ``make test`` does and print its wall time, the CPU
time of the whole process tree, the xdist worker count, the load average and the 20 slowest tests.

    .venv/bin/python tools/bench_suite.py                       # the whole suite, as `make test`
    .venv/bin/python tools/bench_suite.py tests/test_cli.py     # a subset (any pytest arguments)
    .venv/bin/python tools/bench_suite.py --workers 2           # a given worker count (0: no xdist)
    .venv/bin/python tools/bench_suite.py --root /tmp/old       # another checkout of the project (its package
                                                                # and tests first on PYTHONPATH; same venv)

The suite runs as a subprocess of this one, by the command of the checkout's ``make test`` (its Makefile's
recipe as ``make -n test`` prints it, with ``--durations=0`` added; ``--workers`` is its ``PYTEST_WORKERS``).
Figures:

- ``wall_s``: from the start of pytest to its end (s);
- ``cpu_s``: user + system CPU of pytest and every process it waited for (its xdist workers and the
  subprocesses they waited for: ``getrusage(RUSAGE_CHILDREN)``), in CPU-seconds. On a machine shared with
  others this is the figure to compare; wall time depends on their load. It misses what no one waits for: a
  multiprocessing forkserver ends with its worker unreaped, so its work (the fuzz campaigns' readers, forked
  figure sinks) is not in it; ``--cpu`` counts it (``cpu.live_children_s``) and adds it to ``cpu_all_s``;
- ``cores_busy``: ``cpu_s / wall_s``, how many cores the suite kept busy on average;
- ``load_start`` / ``load_mean`` / ``load_end``: the 1-minute load average before, sampled every 5 s during,
  and after the run;
- ``workers``: the xdist workers of the run (``-n``; for ``auto`` pytest-xdist's count).

With ``--cpu`` each pytest process keeps a per-test CPU ledger (``tests/cpu_support.py``, through
``FTO_TESTS_CPU_JSON``) and the figures add ``cpu``: the tests that took the most CPU-seconds (own + waited-for
children), per module, per worker (its CPU, collection CPU, the tests' CPU, when its last test ended and how
long it then idled while another still ran: ``idle_tail_s``), and the count of subprocesses and of CLI
(``fto-fmi``) subprocesses started.

The last line is one JSON object with these figures, the test counts and the slowest tests.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SLOWEST = 40
_DURATION = re.compile(r"^\s*([0-9.]+)s (call|setup|teardown)\s+(\S+)")
_COUNTS = re.compile(r"(\d+) (passed|failed|skipped|errors?|xfailed|xpassed|deselected)")


def load1() -> float:
    """The 1-minute load average."""
    return os.getloadavg()[0]


class LoadSampler(threading.Thread):
    """The 1-minute load average every ``every`` s until :meth:`stop`."""

    def __init__(self, every: float = 5.0) -> None:
        super().__init__(daemon=True)
        self.every = every
        self.samples: list[float] = []
        self._done = threading.Event()

    def run(self) -> None:
        while not self._done.wait(self.every):
            self.samples.append(load1())

    def stop(self) -> None:
        self._done.set()
        self.join()


def pytest_command(root: Path, workers: str | None, args: Sequence[str]) -> list[str]:
    """The command ``make test`` runs in ``root`` (its Makefile's recipe, ``make -n``; PYTEST_WORKERS=``workers``
    when given), this interpreter for the venv's, every duration reported, ``args`` appended."""
    make = ["make", "-n", "-s", "-C", str(root), "--no-print-directory", "test"]
    if workers is not None:
        make.append(f"PYTEST_WORKERS={workers}")
    recipe = subprocess.run(make, capture_output=True, text=True, check=True).stdout
    line = next(ln for ln in reversed(recipe.splitlines()) if " -m pytest " in ln)
    words = shlex.split(line)
    at = words.index("-m") - 1  # the venv's python (relative to the root): this one, the same venv
    return [*words[:at], sys.executable, *words[at + 1:], "--durations=0", "-rN", *args]


def worker_count(command: Sequence[str]) -> int:
    """The xdist workers ``command`` starts: its ``-n`` number, or for ``auto`` pytest-xdist's count (psutil's
    physical cores); 0 without ``-n``."""
    words = list(command)
    value = words[words.index("-n") + 1] if "-n" in words else "0"
    if value.isdigit():
        return int(value)
    import psutil

    return int(psutil.cpu_count(logical=False) or os.cpu_count() or 1)


def slowest(output: str, n: int = SLOWEST) -> list[dict[str, object]]:
    """The ``n`` longest phases (call, setup, teardown) from pytest's ``--durations=0`` report."""
    rows = []
    for line in output.splitlines():
        found = _DURATION.match(line)
        if found:
            rows.append({"s": float(found.group(1)), "phase": found.group(2), "test": found.group(3)})
    rows.sort(key=lambda r: -float(r["s"]))  # type: ignore[arg-type]
    return rows[:n]


def counts(output: str) -> dict[str, int]:
    """Test counts from pytest's last summary line."""
    lines = [ln for ln in output.splitlines() if re.search(r"\d+ (passed|failed)", ln)]
    if not lines:
        return {}
    return {kind.rstrip("s") if kind.startswith("error") else kind: int(num)
            for num, kind in _COUNTS.findall(lines[-1])}


def cpu_ledgers(folder: Path, top: int = SLOWEST) -> dict[str, object]:
    """Sum the per-worker ledgers ``tests/cpu_support.py`` wrote in ``folder``: the ``top`` tests and modules by
    CPU-seconds, each worker's CPU and idle tail, the subprocess and CLI start counts."""
    docs = [json.loads(p.read_text()) for p in sorted(folder.glob("cpu-*.json"))]
    tests: dict[str, dict[str, float]] = {}
    workers = []
    for doc in docs:
        for name, row in doc["tests"].items():
            row = dict(row, cpu_s=round(row.get("self_s", 0.0) + row.get("children_s", 0.0), 3), worker=doc["worker"])
            tests[name] = row
        ends = [r["end"] for r in doc["tests"].values() if "end" in r]
        workers.append({"worker": doc["worker"], "cpu_s": round(doc["total_self_s"] + doc["total_children_s"], 2),
                        "collection_cpu_s": doc["collection_cpu_s"],
                        "tests_cpu_s": round(sum(r.get("self_s", 0) + r.get("children_s", 0)
                                                 for r in doc["tests"].values()), 2),
                        "last_end": max(ends, default=0.0)})
    last = max((w["last_end"] for w in workers), default=0.0)
    for w in workers:
        w["idle_tail_s"] = round(last - float(w.pop("last_end")), 1)
    modules: dict[str, float] = {}
    for name, row in tests.items():
        mod = name.split("::", 1)[0]
        modules[mod] = modules.get(mod, 0.0) + row["cpu_s"]
    ranked = sorted(tests.items(), key=lambda kv: -kv[1]["cpu_s"])[:top]
    return {"workers": workers,
            "tests_cpu_s": round(sum(r["cpu_s"] for r in tests.values()), 2),
            "live_children_s": round(sum(r.get("live_children_s", 0.0) for r in tests.values()), 2),
            "popen": sum(int(r.get("popen", 0)) for r in tests.values()),
            "cli_starts": sum(int(r.get("cli", 0)) for r in tests.values()),
            "top_tests": [{"test": n, "cpu_s": r["cpu_s"], "children_s": r.get("children_s", 0.0),
                           "wall_s": r.get("wall_s", 0.0), "cli": r.get("cli", 0), "worker": r["worker"]}
                          for n, r in ranked],
            "top_modules": [{"module": m, "cpu_s": round(c, 2)}
                            for m, c in sorted(modules.items(), key=lambda kv: -kv[1])[:top]]}


def cpu_s_all(cpu: dict[str, object], tree_cpu_s: float) -> float:
    """The run's CPU-seconds with the unwaited children the ledgers saw (``tree_cpu_s``: RUSAGE_CHILDREN's)."""
    return tree_cpu_s + float(cpu["live_children_s"])  # type: ignore[arg-type]


def run_suite(command: Sequence[str], root: Path, cpu_folder: Path | None = None) -> dict[str, object]:
    """Run ``command`` (words; a leading ``env -u VAR``, as the Makefile's, honoured) in ``root``, measure it."""
    env = dict(os.environ)
    command = list(command)
    if command[:1] == ["env"]:
        while len(command) > 2 and command[1] == "-u":
            env.pop(command[2], None)
            del command[1:3]
        command = command[1:]
    if root != ROOT:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH", "")) if p)
    if cpu_folder is not None:
        env["FTO_TESTS_CPU_JSON"] = str(cpu_folder)
    sampler = LoadSampler()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start_load = load1()
    sampler.start()
    t0 = time.monotonic()
    proc = subprocess.run(list(command), cwd=root, env=env, capture_output=True, text=True, check=False)
    wall = time.monotonic() - t0
    sampler.stop()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    output = proc.stdout + proc.stderr
    samples = sampler.samples or [start_load]
    figures: dict[str, object] = {
            "root": str(root), "command": " ".join(command[1:]), "returncode": proc.returncode,
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "cores_busy": round(cpu / wall, 2),
            "workers": worker_count(command), "cores": os.cpu_count(),
            "load_start": round(start_load, 2), "load_mean": round(sum(samples) / len(samples), 2),
            "load_end": round(load1(), 2), "counts": counts(output), "slowest": slowest(output),
            "tail": output.strip().splitlines()[-3:], "output": output}
    if cpu_folder is not None:
        ledgers = cpu_ledgers(cpu_folder)
        figures["cpu"] = ledgers
        figures["cpu_all_s"] = round(cpu_s_all(ledgers, cpu), 2)
    return figures


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", help="xdist workers (a number, 'auto', or 0 for none; default: as make test)")
    parser.add_argument("--root", type=Path, default=ROOT, help="the checkout to test (default: this one)")
    parser.add_argument("--save", type=Path, help="write pytest's whole output (every duration) to this file")
    parser.add_argument("--cpu", action="store_true", help="per-test CPU ledger (tests/cpu_support.py)")
    parser.add_argument("--cpu-dir", type=Path, help="with --cpu: keep the per-worker ledgers in this folder")
    parser.add_argument("pytest_args", nargs=argparse.REMAINDER, help="pytest arguments (default: the suite)")
    args = parser.parse_args(argv)
    root = args.root.resolve()
    with tempfile.TemporaryDirectory(prefix="bench-suite-cpu-") as folder:
        ledgers = args.cpu_dir or Path(folder)
        figures = run_suite(pytest_command(root, args.workers, args.pytest_args), root, ledgers if args.cpu else None)
    output = str(figures.pop("output"))
    if args.save:
        args.save.write_text(output)
    print(f"{figures['command']}  (in {root})")
    print(f"wall {figures['wall_s']:.1f} s, CPU {figures['cpu_s']:.1f} s ({figures['cores_busy']:.2f} of "
          f"{figures['cores']} cores busy), {figures['workers']} workers, load {figures['load_start']:.2f} -> "
          f"mean {figures['load_mean']:.2f} -> {figures['load_end']:.2f}; {figures['counts']}")
    for row in figures["slowest"]:  # type: ignore[attr-defined]
        print(f"  {row['s']:7.2f} s {row['phase']:<8} {row['test']}")
    cpu = figures.get("cpu")
    if isinstance(cpu, dict):
        print(f"tests' CPU {cpu['tests_cpu_s']:.1f} s (of it {cpu['live_children_s']:.1f} s in children no one "
              f"waited for: forkservers); {cpu['popen']} subprocesses, {cpu['cli_starts']} of the CLI")
        for w in cpu["workers"]:
            print(f"  worker {w['worker']}: CPU {w['cpu_s']:.1f} s (collection {w['collection_cpu_s']:.1f}, tests "
                  f"{w['tests_cpu_s']:.1f}), idle at the end {w['idle_tail_s']:.1f} s")
        for row in cpu["top_tests"]:
            print(f"  {row['cpu_s']:7.2f} CPU-s ({row['children_s']:6.2f} children, {row['wall_s']:6.2f} s wall, "
                  f"{row['cli']} CLI) {row['test']}")
        for row in cpu["top_modules"]:
            print(f"  {row['cpu_s']:7.2f} CPU-s {row['module']}")
    for line in figures["tail"]:  # type: ignore[attr-defined]
        print(f"  | {line}")
    print(json.dumps(figures))
    return int(figures["returncode"])  # type: ignore[call-overload]


if __name__ == "__main__":
    sys.exit(main())
