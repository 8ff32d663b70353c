"""The suite's per-test CPU ledger (tests/cpu_support.py) and tools/bench_suite.py's sum of it."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import cpu_support

ROOT = Path(__file__).resolve().parents[1]


def _bench_suite():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("bench_suite", ROOT / "tools" / "bench_suite.py")
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def _run_one(ledger: cpu_support.CpuLedger, nodeid: str, body) -> None:  # type: ignore[no-untyped-def]
    wrapper = ledger.pytest_runtest_protocol(SimpleNamespace(nodeid=nodeid), None)
    next(wrapper)
    body()
    try:
        next(wrapper)
    except StopIteration:
        pass


def test_a_child_process_cpu_and_its_start_are_counted_for_the_test_that_ran_it(tmp_path: Path) -> None:
    original = subprocess.Popen.__init__
    ledger = cpu_support.CpuLedger(tmp_path, "gw7")
    burn = "s = 0\nfor i in range(3_000_000): s += i"
    _run_one(ledger, "t.py::child", lambda: subprocess.run([sys.executable, "-c", burn], check=True))
    _run_one(ledger, "t.py::idle", lambda: None)
    ledger.pytest_sessionfinish(None)  # type: ignore[arg-type]
    assert subprocess.Popen.__init__ is original  # the count ends with the session
    doc = json.loads((tmp_path / "cpu-gw7.json").read_text())
    child, idle = doc["tests"]["t.py::child"], doc["tests"]["t.py::idle"]
    assert child["children_s"] > 0.05 and child["popen"] == 1 and "cli" not in child
    assert idle["children_s"] == 0 and "popen" not in idle
    assert child["start"] <= child["end"] <= idle["start"] <= idle["end"]


def test_a_running_child_that_no_one_waits_for_is_counted_too(tmp_path: Path) -> None:
    """A forkserver-like child: started in one test, still running after it, its CPU in the test's figure."""
    ledger = cpu_support.CpuLedger(tmp_path, "main")
    burn = "import sys\ns = 0\nfor i in range(3_000_000): s += i\nprint('done', flush=True)\nsys.stdin.read()"
    procs: list[subprocess.Popen] = []  # type: ignore[type-arg]

    def start() -> None:
        procs.append(subprocess.Popen([sys.executable, "-c", burn], stdin=subprocess.PIPE, stdout=subprocess.PIPE))
        assert procs[0].stdout is not None and procs[0].stdout.readline() == b"done\n"
    try:
        _run_one(ledger, "t.py::starts", start)
    finally:
        ledger.pytest_sessionfinish(None)  # type: ignore[arg-type]
        procs[0].communicate(b"")
    row = json.loads((tmp_path / "cpu-main.json").read_text())["tests"]["t.py::starts"]
    assert row["live_children_s"] > 0.05 and row["children_s"] >= row["live_children_s"]


def test_cli_commands_are_told_from_other_processes() -> None:
    assert cpu_support._is_cli([".venv/bin/fto-fmi", "analyze", "x.mcap"])
    assert cpu_support._is_cli([sys.executable, "-m", "fto_fmi", "info"])
    assert cpu_support._is_cli("python -c 'from fto_fmi.cli import main; main()'")
    assert not cpu_support._is_cli(["gcc", "-c", "fto_core.c"])


def test_bench_suite_sums_the_workers_and_their_idle_tail(tmp_path: Path) -> None:
    def doc(worker: str, tests: dict[str, dict[str, float]]) -> str:
        return json.dumps({"worker": worker, "collection_cpu_s": 1.0, "total_self_s": 10.0,
                           "total_children_s": 2.0, "tests": tests})

    (tmp_path / "cpu-gw0.json").write_text(doc("gw0", {
        "a.py::x": {"self_s": 3.0, "children_s": 1.0, "start": 100.0, "end": 110.0, "cli": 1, "popen": 1}}))
    (tmp_path / "cpu-gw1.json").write_text(doc("gw1", {
        "b.py::y": {"self_s": 0.5, "children_s": 0.0, "start": 100.0, "end": 104.0}}))
    summary = _bench_suite().cpu_ledgers(tmp_path)
    assert summary["tests_cpu_s"] == 4.5 and summary["cli_starts"] == 1 and summary["popen"] == 1
    assert [t["test"] for t in summary["top_tests"]] == ["a.py::x", "b.py::y"]
    tails = {w["worker"]: w["idle_tail_s"] for w in summary["workers"]}
    assert tails == {"gw0": 0.0, "gw1": 6.0}
    assert summary["top_modules"][0] == {"module": "a.py", "cpu_s": 4.0}
