#!/usr/bin/env python3
"""Benchmark the test suite: run it (or a named subset) as ``make test`` does and print its wall time, the CPU
time of the whole process tree, the xdist worker count, the load average and the 20 slowest tests.

    .venv/bin/python tools/bench_suite.py                       # the whole suite, as `make test`
    .venv/bin/python tools/bench_suite.py tests/test_cli.py     # a subset (any pytest arguments)
    .venv/bin/python tools/bench_suite.py --workers 2           # a given worker count (0: no xdist)
    .venv/bin/python tools/bench_suite.py --root /tmp/old       # another checkout of the project (its package
                                                                # and tests first on PYTHONPATH; same venv)

The suite runs as a subprocess of this one: ``python -m pytest -q -n WORKERS --dist loadgroup --durations=0``
(WORKERS as the Makefile's ``PYTEST_WORKERS``: unset, the project's default count). Figures:

- ``wall_s``: from the start of pytest to its end (s);
- ``cpu_s``: user + system CPU of pytest and every process it waited for (its xdist workers and the
  subprocesses they waited for: ``getrusage(RUSAGE_CHILDREN)``), in CPU-seconds. On a machine shared with
  others this is the figure to compare; wall time depends on their load;
- ``cores_busy``: ``cpu_s / wall_s``, how many cores the suite kept busy on average;
- ``load_start`` / ``load_mean`` / ``load_end``: the 1-minute load average before, sampled every 5 s during,
  and after the run;
- ``workers``: the xdist worker count pytest reported (``created: N/N workers``; 0 without xdist).

The last line is one JSON object with these figures, the test counts and the slowest tests.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SLOWEST = 20
_DURATION = re.compile(r"^\s*([0-9.]+)s (call|setup|teardown)\s+(\S+)")
_WORKERS = re.compile(r"created: (\d+)/\d+ workers")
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
        self._stop = threading.Event()

    def run(self) -> None:
        while not self._stop.wait(self.every):
            self.samples.append(load1())

    def stop(self) -> None:
        self._stop.set()
        self.join()


def pytest_command(workers: str | None, args: Sequence[str]) -> list[str]:
    """The pytest command line ``make test`` runs, with every duration reported."""
    command = [sys.executable, "-m", "pytest", "-q", "--durations=0", "-rN"]
    if workers is None:
        workers = os.environ.get("PYTEST_WORKERS")
    if workers is None:  # the Makefile's default
        command += ["-n", _makefile_workers(), "--dist", "loadgroup"]
    elif workers != "0":
        command += ["-n", workers, "--dist", "loadgroup"]
    else:
        command += ["-p", "no:xdist"]
    return command + list(args)


def _makefile_workers() -> str:
    """``PYTEST_WORKERS`` as the Makefile of the project sets it by default."""
    found = re.search(r"^PYTEST_WORKERS \?= (.+)$", (ROOT / "Makefile").read_text(), re.MULTILINE)
    value = found.group(1).strip() if found else "auto"
    if value.startswith("$("):  # computed by make: ask make
        out = subprocess.run(["make", "-s", "-C", str(ROOT), "--no-print-directory", "print-test-workers"],
                             capture_output=True, text=True, check=False).stdout.strip()
        return out or "auto"
    return value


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


def run_suite(command: Sequence[str], root: Path) -> dict[str, object]:
    """Run ``command`` in ``root`` and measure it."""
    env = dict(os.environ)
    if root != ROOT:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH", "")) if p)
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
    found = _WORKERS.search(output)
    samples = sampler.samples or [start_load]
    return {"root": str(root), "command": " ".join(command[1:]), "returncode": proc.returncode,
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "cores_busy": round(cpu / wall, 2),
            "workers": int(found.group(1)) if found else 0, "cores": os.cpu_count(),
            "load_start": round(start_load, 2), "load_mean": round(sum(samples) / len(samples), 2),
            "load_end": round(load1(), 2), "counts": counts(output), "slowest": slowest(output),
            "tail": output.strip().splitlines()[-3:], "output": output}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", help="xdist workers (a number, 'auto', or 0 for none; default: as make test)")
    parser.add_argument("--root", type=Path, default=ROOT, help="the checkout to test (default: this one)")
    parser.add_argument("--save", type=Path, help="write pytest's whole output (every duration) to this file")
    parser.add_argument("pytest_args", nargs=argparse.REMAINDER, help="pytest arguments (default: the suite)")
    args = parser.parse_args(argv)
    root = args.root.resolve()
    figures = run_suite(pytest_command(args.workers, args.pytest_args), root)
    output = str(figures.pop("output"))
    if args.save:
        args.save.write_text(output)
    print(f"{figures['command']}  (in {root})")
    print(f"wall {figures['wall_s']:.1f} s, CPU {figures['cpu_s']:.1f} s ({figures['cores_busy']:.2f} of "
          f"{figures['cores']} cores busy), {figures['workers']} workers, load {figures['load_start']:.2f} -> "
          f"mean {figures['load_mean']:.2f} -> {figures['load_end']:.2f}; {figures['counts']}")
    for row in figures["slowest"]:  # type: ignore[attr-defined]
        print(f"  {row['s']:7.2f} s {row['phase']:<8} {row['test']}")
    for line in figures["tail"]:  # type: ignore[attr-defined]
        print(f"  | {line}")
    print(json.dumps(figures))
    return int(figures["returncode"])  # type: ignore[call-overload]


if __name__ == "__main__":
    sys.exit(main())
