"""Fuzzing the FMUs (both models, FMI 2 and 3): mutated serialized states and random call sequences, seeded and
bounded, each run by tests/fmu_fuzz_host.py in a subprocess with a timeout — a segfault or a hang is a failed
test naming the case, not the end of pytest. The forged states that crashed, hung or gave NaN outputs before
the state checks are kept in tests/data/regress/fmu/ (a field by name, resolved against this build's layout by
tests/fmu_state_layout.c), each a test: refused with a logged message, the instance still usable."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Callable
from functools import cache, lru_cache
from pathlib import Path

import pytest
from fmu_support import MODELS, ROBOT, ROBOT_MODELS, ROOT, VERSIONS, built_fmus, load_tool, robot_fmus, robot_models
from run_cache import made_once

HOST = ROOT / "tests" / "fmu_fuzz_host.py"
REGRESS = ROOT / "tests" / "data" / "regress" / "fmu"
SEED = 20261216
STATE_MUTANTS = 300     # random ones per model and version, after the word sweeps (~4 600 states for the observer)
CALL_SEQUENCES = 150    # random call sequences per model and version (5–40 calls each)
TIMEOUT = 120.0         # s per host run; the runs take 1–6 s of CPU each
ARM = ROBOT_MODELS[1]   # Arm_panda, the n-joint plant (the robot observer's model code is FtoObserver's)
ALL = [(m, v) for m in MODELS for v in VERSIONS] + [(ARM, v) for v in VERSIONS]


def _dir(model: str) -> Path:
    if model in ROBOT_MODELS:
        pytest.importorskip("pinocchio")
        return robot_fmus()[(model, 3)].parent
    return built_fmus()[(model, 3)].parent


@pytest.fixture(scope="module")
def fmu_dir() -> Path:
    return _dir("FtoObserver")


@lru_cache(maxsize=1)
def robot_tables() -> Path:
    """The Panda models' variable tables (fmu_support.robot_models) pickled once per run for the hosts: made
    from the URDF through pinocchio, ~0.45 CPU-s that each host of an Arm_panda case would pay again."""
    def build(d: Path) -> None:
        (d / "tables.pickle").write_bytes(pickle.dumps(robot_models()))

    return made_once(f"robot-tables-{ROBOT}", build) / "tables.pickle"


def run_host(*args: object, timeout: float = TIMEOUT) -> list[str]:
    """Run the host; its stdout lines. A crash, a hang or an oracle failure fails the test with the case."""
    cmd = [sys.executable, str(HOST), *map(str, args)]
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    if args[1] in ROBOT_MODELS:
        env["FTO_FUZZ_ROBOT_TABLES"] = str(robot_tables())
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False, env=env)
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        cases = [line for line in out.splitlines() if line.startswith("case ")]
        pytest.fail(f"the FMU hung (no end within {timeout} s) at {cases[-1] if cases else 'start'}: {cmd}")
    lines = res.stdout.splitlines()
    if res.returncode != 0:
        cases = [line for line in lines if line.startswith("case ")]
        fails = [line for line in lines if line.startswith("FAIL ")]
        what = f"crashed (signal {-res.returncode})" if res.returncode < 0 else f"exit {res.returncode}"
        pytest.fail(f"the FMU host {what} at {cases[-1] if cases else 'start'}: {fails or res.stderr[-2000:]}")
    return lines


@cache
def campaign(model: str, version: int) -> dict[str, dict[str, int]]:
    """The summaries ("states", "calls") of one host running both campaigns of a model and version: the
    STATE_MUTANTS mutated states (seed SEED), then the CALL_SEQUENCES call sequences (seed SEED + 1) on a fresh
    instance — one process start-up (interpreter, fmpy, extraction) for the two tests. A crash or a hang
    fails both tests, naming the case (not cached: the next test runs the host again)."""
    lines = run_host("campaign", model, version, SEED, STATE_MUTANTS, _dir(model), SEED + 1, CALL_SEQUENCES,
                     timeout=2 * TIMEOUT)
    out = {}
    for line in lines:
        if line.startswith("summary "):
            _, mode, summary = line.split(" ", 2)
            out[mode] = json.loads(summary)
    assert set(out) == {"states", "calls"}, lines[-5:]
    return out


@pytest.fixture(scope="module")
def campaigns() -> Callable[[str, int], dict[str, dict[str, int]]]:
    """:func:`campaign` (module scope: the states and calls tests of a model share one host run, so they run
    on one xdist worker)."""
    return campaign


@pytest.mark.parametrize(("model", "version"), ALL)
def test_mutated_serialized_states_never_crash_hang_or_read_non_finite(campaigns, model, version):
    summary = campaigns(model, version)["states"]
    # both outcomes were exercised: forgeries refused, harmless changes (the terms cache, noise) accepted
    assert summary["refused"] > 300 and summary["accepted"] > 50, summary


@pytest.mark.parametrize(("model", "version"), ALL)
def test_random_call_sequences_never_crash_hang_or_read_non_finite(campaigns, model, version):
    summary = campaigns(model, version)["calls"]
    assert summary["sequences"] == CALL_SEQUENCES
    assert 0 < summary["failed_calls"] < summary["calls"], summary  # hostile calls refused, others went through


# ------------------------------------------------------------------------------------------- regressions
def _regression_files() -> list[Path]:
    return sorted(REGRESS.glob("*.json"))


@lru_cache(maxsize=2)
def state_layout(model: str) -> dict:
    """This build's serialized-state layout of ``model`` (tests/fmu_state_layout.c, compiled against the
    generated tables)."""
    build = load_tool("build_fmu")
    gen = load_tool("gen_fmu_sources")
    with tempfile.TemporaryDirectory(prefix="fto-layout-") as tmp_name:
        tmp = Path(tmp_name)
        gen.generate(tmp / "gen")
        exe = tmp / "layout"
        cmd = [build.CC, "-std=c99", *build.WARNINGS, f"-I{tmp / 'gen' / model}", f"-I{build.SRC}",
               *(["-DLAYOUT_ARM"] if model == "TwoLinkArm" else []), str(ROOT / "tests" / "fmu_state_layout.c"),
               "-o", str(exe)]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        assert res.returncode == 0, res.stderr
        out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, check=True).stdout
    return json.loads(out)


@lru_cache(maxsize=4)
def regression_results(model: str, version: int, fmu_dir: Path) -> dict[str, dict]:
    """Every regression case of ``model`` tried in one host run: name → result."""
    cases = [json.loads(p.read_text()) for p in _regression_files()]
    cases = [c for c in cases if c["model"] == model]
    with tempfile.TemporaryDirectory(prefix="fto-regress-") as tmp_name:
        batch = Path(tmp_name) / "batch.json"
        batch.write_text(json.dumps({"layout": state_layout(model), "cases": cases}))
        lines = run_host("regress", model, version, 0, 0, fmu_dir, batch)
    results = [json.loads(line.split(" ", 1)[1]) for line in lines if line.startswith("result ")]
    return {r["name"]: r for r in results}


def test_the_regression_corpus_covers_the_reported_forgeries():
    cases = [json.loads(p.read_text()) for p in _regression_files()]
    observer = {c["offset_when_found"] for c in cases if c["model"] == "FtoObserver"}
    arm = {c["offset_when_found"] for c in cases if c["model"] == "TwoLinkArm"}
    assert {504, 1040} <= observer and {536, 636, 644, 692} <= arm  # the crashes and hang
    for path in _regression_files():
        case = json.loads(path.read_text())
        assert path.stem == case["name"] and case["model"] in MODELS and case["before_the_fix"]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("path", _regression_files(), ids=lambda p: p.stem)
def test_a_regression_forged_state_is_refused_with_a_message(fmu_dir, path, version):
    case = json.loads(path.read_text())
    layout = state_layout(case["model"])
    assert case["field"] in layout["fields"], f"{case['field']} is not a field of this build's layout"
    result = regression_results(case["model"], version, fmu_dir)[case["name"]]
    assert result["outcome"] == "refused", result
    fn = "fmi2DeSerializeFMUstate" if version == 2 else "fmi3DeserializeFMUState"
    assert [m for m in result["messages"] if m.startswith(f"{fn}: forged or corrupt state of {case['model']}: ")]
    assert result["usable"], result
