"""The suite's run order (conftest's :data:`SLOW_FIRST`): the longest tests are handed out first, each entry
names a module and test that exist (a stale name would silently order nothing), and ``make test`` keeps that
order (``--no-loadscope-reorder``: else pytest-xdist sends the groups with the most tests first)."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import conftest

ROOT = Path(__file__).resolve().parents[1]


def _rank(nodeid: str) -> int:
    return conftest._module_rank(SimpleNamespace(nodeid=nodeid))  # type: ignore[arg-type]


def test_the_guest_and_the_named_tests_come_first_and_the_rest_keep_their_order() -> None:
    last = len(conftest.SLOW_FIRST)
    assert _rank("tests/test_socketcan_uml.py::test_harness_returns_exit_codes_outputs_and_files") == 0
    sanitizers = "tests/test_robot_arm_fmu.py::test_arm_fmu_under_address_and_undefined_sanitizers"
    assert _rank(sanitizers) == 1
    # the module's other tests come with the module's own entry, later
    assert _rank("tests/test_robot_arm_fmu.py::test_hostile_use_of_the_arm_fmu[2]") == conftest.SLOW_FIRST.index(
        "test_robot_arm_fmu.py") > 1
    # a test entry is a prefix: it takes the test's parametrisations and longer names
    live = conftest.SLOW_FIRST.index("test_live_remote.py::test_sim_arm_and_listener_in_separate_processes")
    assert _rank("tests/test_live_remote.py::test_sim_arm_and_listener_in_separate_processes") == live
    assert _rank("tests/test_live_remote.py::test_sim_arm_and_listener_in_separate_processes_on_the_udp_loopback_bus"
                 ) == live
    assert _rank("tests/test_live_remote.py::test_listener_reconnects_when_the_bridge_goes_away") == \
        conftest.SLOW_FIRST.index("test_live_remote.py") > live
    assert _rank("tests/test_cli.py::test_json_and_quiet_results") == last  # not named: after every named one


def test_every_entry_names_a_module_and_a_test_that_exist() -> None:
    modules = [e.partition("::")[0] for e in conftest.SLOW_FIRST]
    assert len(set(conftest.SLOW_FIRST)) == len(conftest.SLOW_FIRST)
    for entry, module in zip(conftest.SLOW_FIRST, modules, strict=True):
        path = ROOT / "tests" / module
        assert path.is_file(), entry
        prefix = entry.partition("::")[2]
        if prefix:
            assert re.search(rf"^def {re.escape(prefix)}\w*\(", path.read_text(encoding="utf-8"), re.M), entry
            # a test entry comes before its module's entry (if any), else the module's entry takes it first
            if module in conftest.SLOW_FIRST:
                assert conftest.SLOW_FIRST.index(module) > conftest.SLOW_FIRST.index(entry), entry


def test_make_test_keeps_the_order() -> None:
    recipe = (ROOT / "Makefile").read_text(encoding="utf-8").split("\ntest:", 1)[1].split("\n\n", 1)[0]
    assert "--dist loadgroup" in recipe and "--no-loadscope-reorder" in recipe
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert all("--no-loadscope-reorder" in line for line in ci.splitlines() if "--dist loadgroup" in line)
