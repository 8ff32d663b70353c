"""Shared fixtures (the paper scenario's simulated run, seed 0, made once per session) and the rules that let
``make test`` run the suite on several pytest-xdist workers (``-n auto --dist loadgroup``):

- the slowest modules are collected first (:data:`SLOW_FIRST`), so the workers finish together;
- a test that uses a fixture of module, class or package scope runs on the same worker as the other tests of
  its module (an ``xdist_group`` named after the module, added here unless the test names a group itself),
  so such a fixture (a booted guest, generated logs, a cluster) is made once, not once per worker;
- artefacts every worker needs (the FMU builds) are made once per run in a folder shared by the workers, and
  compiled ones (the Panda's FMUs, the sanitizer builds) are kept between runs keyed by the hash of their
  sources (:mod:`run_cache`); a C file several builds compile alike is compiled once (:mod:`cc_cache`);
- a test writes only below its ``tmp_path`` / ``tmp_path_factory`` and binds only ports the OS chose
  (port 0, ``free_port()``), never a fixed one.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import cc_cache
import cpu_support
import pytest
import run_cache

import fto_fmi
from fto_fmi.sim import SimRun, paper_scenario

_SHARED_SCOPES = {"module", "class", "package"}
#: What takes the longest wall time (a booted guest, sanitizer builds and runs, real-time processes, a dask
#: cluster, FMU builds, Python-plant oracles), run first so that no worker is left with a long one at the end
#: while the other idles; everything else follows in its usual order. An entry is a module (``test_x.py``) or
#: the tests of it whose names begin so (``test_x.py::test_y``); order of the entries = order of the run
#: (longest first, from ``tools/bench_suite.py``'s durations). ``make test`` passes ``--no-loadscope-reorder``:
#: without it pytest-xdist hands out the groups with the most tests first, whatever their length.
#: A module's own tests keep their order; unknown names are ignored.
SLOW_FIRST = ("test_socketcan_uml.py",
              "test_robot_arm_fmu.py::test_arm_fmu_under_address_and_undefined_sanitizers",
              "test_analyze_dask.py", "test_live_remote.py::test_sim_arm_and_listener_in_separate_processes",
              "test_fuzz_logs.py", "test_core.py::test_c_sources_under_sanitizers", "test_plots_reuse.py",
              "test_robot_planar.py", "test_report.py", "test_cli_options.py::test_reproduce_shows",
              "test_robot_arm_fmu.py", "test_fmu_hostile.py", "test_robot_fmu.py", "test_fuzz_fmu.py",
              "test_fmu.py", "test_arm_c.py", "test_plant_c.py", "test_analyze_progress.py",
              "test_figure_preload.py", "test_analyze_forked_sinks.py", "test_live_remote.py",
              "test_reflex_remote.py", "test_logs_formats.py", "test_scheme.py", "test_sim.py",
              "test_worker_session.py", "test_analyze_fleet.py", "test_reproduce.py")


def pytest_configure(config: pytest.Config) -> None:
    if not hasattr(config, "workerinput"):  # the controller (or the one process without xdist)
        _compile_package()
    run_cache.start_run()  # the controller's folder; its xdist workers inherit it through the environment
    cache = getattr(config, "cache", None)  # pytest's cache folder keeps compiled artefacts between runs
    if cache is not None and not os.environ.get(run_cache.BUILD_ENV):
        os.environ[run_cache.BUILD_ENV] = str(cache.mkdir("fto-builds"))
    _use_cc_cache()
    cpu_support.register(config)  # FTO_TESTS_CPU_JSON: per-test CPU (tools/bench_suite.py --cpu)


def _compile_package() -> None:
    """The package's bytecode (``__pycache__``, as its first import would write it; 135 modules, 0.7 CPU-s)
    written before any test runs: the User-Mode Linux guest of the first test runs ``fto-fmi`` from the
    read-only host with bytecode writes off (:mod:`fto_fmi.uml`), so without it each of the guest's Python
    processes compiles every module it imports anew, slowly, under the guest's kernel. Nothing when the run
    writes no bytecode (``PYTHONDONTWRITEBYTECODE``)."""
    if sys.dont_write_bytecode:
        return
    import compileall

    compileall.compile_dir(str(Path(fto_fmi.__file__).parent), quiet=2)


def _use_cc_cache() -> None:
    """``$CC`` of the builds the tests make becomes :mod:`cc_cache`'s shim around the real compiler, so a
    translation unit several builds share is compiled once (``FTO_TESTS_NO_CC_CACHE=1``: the compiler itself).
    Set by the controller; the xdist workers inherit it."""
    if os.environ.get(cc_cache.REAL_ENV) or os.environ.get("FTO_TESTS_NO_CC_CACHE"):
        return
    real = os.environ.get("CC", "gcc")
    if shutil.which(real) is None:  # no compiler: the builds report it themselves, as without the shim
        return
    os.environ[cc_cache.REAL_ENV] = real
    os.environ[cc_cache.OBJECTS_ENV] = str(run_cache.build_dir() / "cc-objects")
    os.environ["CC"] = str(cc_cache.write_shim(run_cache.run_dir()))


def pytest_unconfigure(config: pytest.Config) -> None:
    run_cache.end_run()


def _module_rank(item: pytest.Item) -> int:
    """The index of the first :data:`SLOW_FIRST` entry naming ``item``'s module or ``item`` itself."""
    module, _, test = item.nodeid.partition("::")
    name = module.rsplit("/", 1)[-1]
    for rank, entry in enumerate(SLOW_FIRST):
        mod, _, prefix = entry.partition("::")
        if mod == name and test.startswith(prefix):
            return rank
    return len(SLOW_FIRST)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    items.sort(key=_module_rank)  # stable: the same order on every worker, as xdist requires
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        defs = (d for ds in info.name2fixturedefs.values() for d in ds)
        if any(d.scope in _SHARED_SCOPES for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


@pytest.fixture(scope="session")
def paper_run() -> SimRun:
    """The paper scenario, noise seed 0 (4001 samples at 1 ms)."""
    return paper_scenario().run(seed=0)


@pytest.fixture(scope="session")
def paper_run_noiseless() -> SimRun:
    """The paper scenario with every noise variance 0."""
    return paper_scenario().without_noise().run(seed=0)
