"""Per-test CPU ledger: when ``FTO_TESTS_CPU_JSON`` names a folder, every pytest process (each xdist worker,
or the one process without xdist) writes ``cpu-<worker>.json`` there at its end, with

- ``tests``: per test id, the CPU-seconds (user + system) of the process itself (``self_s``) and of its
  child processes during the test (``children_s``): those it waited for (``getrusage(RUSAGE_CHILDREN)``: a
  ``fto-fmi`` subprocess, a compiler) and those still running (``live_children_s``, from ``/proc``: a
  multiprocessing forkserver and what it forked and reaped, which no one waits for until the process ends,
  so ``RUSAGE_CHILDREN`` of the whole run never sees it), its wall time (``wall_s``) and its start
  and end on the shared clock (``start`` / ``end``: ``time.time()``, s, so the workers' timelines line up);
- ``collection_cpu_s``: the process's CPU from its start to the end of collection (imports of conftest and
  the test modules, assertion rewriting);
- ``subprocess_starts``: per test, how many ``subprocess.Popen`` it started and how many of them ran the
  package's CLI (``fto-fmi`` or ``-m fto_fmi``), each paying the interpreter start and the CLI's imports.

``tools/bench_suite.py --cpu`` sets the variable and sums the files. The ledger only reads clocks; it changes
no test.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

ENV = "FTO_TESTS_CPU_JSON"


def _cpu(who: int) -> float:
    """User + system CPU-seconds of ``who`` (``RUSAGE_SELF`` or ``RUSAGE_CHILDREN``)."""
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def _live_children_cpu() -> float:
    """User + system CPU-seconds of this process's running children and of the children they waited for
    (``/proc/<pid>/stat`` utime, stime, cutime, cstime); 0 where ``/proc`` does not list children."""
    total = 0
    for children in Path("/proc/self/task").glob("*/children"):
        try:
            pids = children.read_text().split()
        except OSError:
            continue
        for pid in pids:
            try:
                stat = Path(f"/proc/{pid}/stat").read_text()
            except OSError:  # ended meanwhile: reaped, so in RUSAGE_CHILDREN, or a zombie's own count lost
                continue
            fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state is field 3, utime field 14
            total += sum(int(v) for v in fields[11:15])
    return total / _TICKS


_TICKS = os.sysconf("SC_CLK_TCK")


def _is_cli(args: Any) -> bool:
    """Whether a Popen ``args`` runs the package's command line (``fto-fmi …`` or ``python -m fto_fmi …``)."""
    words = [args] if isinstance(args, (str, bytes, os.PathLike)) else list(args)
    text = " ".join(os.fsdecode(w) if isinstance(w, (bytes, os.PathLike)) else str(w) for w in words)
    return "fto-fmi" in text or "-m fto_fmi" in text or "fto_fmi.cli" in text


class CpuLedger:
    """The pytest plugin: per-test CPU, wall and subprocess starts, written as JSON at the session's end."""

    def __init__(self, folder: Path, worker: str) -> None:
        self.folder = folder
        self.worker = worker
        self.tests: dict[str, dict[str, float | int]] = {}
        self.collection_cpu_s = 0.0
        self._current: str | None = None
        self._popen_init = subprocess.Popen.__init__
        ledger = self

        def counting_init(popen: subprocess.Popen, args: Any, *a: Any, **kw: Any) -> None:
            if ledger._current is not None:
                row = ledger.tests.setdefault(ledger._current, {})
                row["popen"] = int(row.get("popen", 0)) + 1
                if _is_cli(args):
                    row["cli"] = int(row.get("cli", 0)) + 1
            ledger._popen_init(popen, args, *a, **kw)

        subprocess.Popen.__init__ = counting_init  # type: ignore[method-assign, assignment]

    def pytest_collection_finish(self, session: pytest.Session) -> None:
        self.collection_cpu_s = _cpu(resource.RUSAGE_SELF)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item: pytest.Item, nextitem: pytest.Item | None):  # type: ignore[no-untyped-def]
        self._current = item.nodeid
        own, kids, live, start = (_cpu(resource.RUSAGE_SELF), _cpu(resource.RUSAGE_CHILDREN), _live_children_cpu(),
                                  time.time())
        yield
        end = time.time()
        row = self.tests.setdefault(item.nodeid, {})
        live_delta = _live_children_cpu() - live  # a child reaped meanwhile moved to RUSAGE_CHILDREN: still right
        row.update(self_s=round(_cpu(resource.RUSAGE_SELF) - own, 3),
                   children_s=round(_cpu(resource.RUSAGE_CHILDREN) - kids + live_delta, 3),
                   live_children_s=round(live_delta, 3),
                   wall_s=round(end - start, 3), start=round(start, 3), end=round(end, 3))
        self._current = None

    def pytest_sessionfinish(self, session: pytest.Session) -> None:
        subprocess.Popen.__init__ = self._popen_init  # type: ignore[method-assign, assignment]
        self.folder.mkdir(parents=True, exist_ok=True)
        doc = {"worker": self.worker, "collection_cpu_s": round(self.collection_cpu_s, 3),
               "total_self_s": round(_cpu(resource.RUSAGE_SELF), 3),
               "total_children_s": round(_cpu(resource.RUSAGE_CHILDREN) + _live_children_cpu(), 3),
               "live_children_s": round(_live_children_cpu(), 3), "tests": self.tests}
        (self.folder / f"cpu-{self.worker}.json").write_text(json.dumps(doc))


def register(config: pytest.Config) -> None:
    """Register the ledger when ``FTO_TESTS_CPU_JSON`` is set, in a worker or the one process (not in an xdist
    controller, which runs no test)."""
    folder = os.environ.get(ENV)
    if not folder:
        return
    worker = getattr(config, "workerinput", {}).get("workerid")
    if worker is None and config.getoption("numprocesses", None) not in (None, 0, "0"):
        return  # the controller of workers
    config.pluginmanager.register(CpuLedger(Path(folder), worker or "main"), "fto-cpu-ledger")
