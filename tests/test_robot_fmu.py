"""FtoObserver_<robot> FMUs (``fto-fmi fmu build --robot / --urdf``): validation, variables, and the FMU's
estimate on the shipped Panda log equal to ``analyze --robot panda``'s."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from run_cache import built_once

pytest.importorskip("pinocchio")
fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402
from fmu_support import Slave, robot_fmus  # noqa: E402
from robot_hostile import KINDS, hostile_session  # noqa: E402  # KINDS: the observer enumeration, 1, 2, …

from fto_fmi.analysis import AnalyzeOptions, read_samples, run_analysis  # noqa: E402
from fto_fmi.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PANDA_LOG = ROOT / "logs" / "panda_collision.mcap"
VERSIONS = (2, 3)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="building FMUs needs gcc")


@pytest.fixture(scope="module")
def panda_fmus() -> dict[int, Path]:
    """FtoObserver_panda of ``fto-fmi fmu build --robot panda --out DIR`` (fmu_support.robot_fmus)."""
    fmus = robot_fmus()
    assert sorted(p.name for p in fmus.values()) == sorted(p.name for p in fmus[("Arm_panda", 2)].parent.iterdir())
    return {v: fmus[("FtoObserver_panda", v)] for v in VERSIONS}


@pytest.mark.parametrize("version", VERSIONS)
def test_robot_fmu_validates_and_has_n_joint_variables(panda_fmus: dict[int, Path], version: int) -> None:
    path = str(panda_fmus[version])
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path)
    assert md.coSimulation.modelIdentifier == "FtoObserver_panda"
    names = {v.name: v for v in md.modelVariables}
    for base in ("q", "qd", "tau", "tau_ext", "p_hat", "collision", "K1", "threshold"):
        if version == 2:
            assert [f"{base}[{j}]" in names for j in range(1, 8)] == [True] * 7 and f"{base}[8]" not in names
        else:
            assert [int(d.start) for d in names[base].dimensions] == [7]
    assert {"observer", "alpha", "max_step"} <= set(names) and not {"l1", "m1", "g0", "Fc", "Fc[1]"} & set(names)


def _inputs(samples, version: int) -> np.ndarray:  # noqa: ANN001
    n = samples.q.shape[1]
    if version == 2:
        names, cols = [], []
        for key in ("q", "qd", "tau"):
            for j in range(n):
                names.append(f"{key}[{j + 1}]")
                cols.append(getattr(samples, key)[:, j])
        return np.rec.fromarrays([samples.t, *cols], names=["time", *names])
    dt = np.dtype([("time", float), *((key, float, (n,)) for key in ("q", "qd", "tau"))])
    sig = np.zeros(len(samples), dtype=dt)
    sig["time"] = samples.t
    for key in ("q", "qd", "tau"):
        sig[key] = getattr(samples, key)
    return sig


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", ["FTO", "STA"])
def test_simulate_fmu_equals_analyze_on_the_panda_log(panda_fmus: dict[int, Path], version: int,
                                                      kind: str) -> None:
    """The FMU on the log's signals (fmpy.simulate_fmu, a step per sample) gives analyze's estimate to 1e-9.

    Momentum-family observers: their estimate is a function of the state alone, so simulate_fmu's order (the
    output at t + h recorded before the inputs of t + h are set) is the analyser's; a velocity-family estimate
    M(q) z also reads the current q and needs a master that sets the inputs before reading."""
    options = AnalyzeOptions(robot="panda", observers=(kind,), plots=False, parquet=False, overlay=False)
    samples = read_samples(PANDA_LOG, options)
    samples = samples.take(slice(0, 1500))  # 1.5 s: the first collision (1.2 s) and its release
    analysis = run_analysis(samples, options)
    ref = analysis.estimates.tau_ext[kind]
    s = analysis.samples
    dt = float(s.t[1] - s.t[0])
    assert np.allclose(np.diff(s.t), dt, rtol=1e-9, atol=0)  # the log is uniformly sampled
    out = [f"tau_ext[{j}]" for j in range(1, 8)] if version == 2 else ["tau_ext"]
    res = fmpy.simulate_fmu(str(panda_fmus[version]), start_time=float(s.t[0]), stop_time=float(s.t[-1]),
                            output_interval=dt, step_size=dt, input=_inputs(s, version), output=out,
                            start_values={"observer": 1 + KINDS.index(kind)})
    got = np.column_stack([res[o] for o in out]) if version == 2 else res["tau_ext"]
    assert got.shape == ref.shape
    scale = float(np.abs(ref).max())
    assert scale > 1.0  # a real estimate: the collision shows
    assert float(np.abs(got - ref).max()) <= 1e-9 * scale


def test_build_robot_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fmu", "build", "--robot-params", str(tmp_path / "x.toml"), "--out", str(tmp_path)]) == 2
    assert "--robot-params needs --robot or --urdf" in capsys.readouterr().err
    assert main(["fmu", "build", "--robot", "nosuch", "--out", str(tmp_path)]) == 2
    assert "unknown robot 'nosuch'" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _open_loop(path: Path, version: int, s, kind: str) -> np.ndarray:  # noqa: ANN001
    """fmpy's low-level API: inputs of t[k] set, the estimate read, then doStep (the analyser's order)."""
    slave = Slave("FtoObserver_panda", version, "obs", path=path).instantiate()
    out = np.empty(s.q.shape)
    try:
        slave.initialize(float(s.t[0]), observer=kind, q=s.q[0], qd=s.qd[0], tau=s.tau[0])
        for k in range(len(s.t)):
            if k > 0:
                slave.set(q=s.q[k], qd=s.qd[k], tau=s.tau[k])
            out[k] = slave.get("tau_ext")
            if k + 1 < len(s.t):
                slave.do_step(float(s.t[k]), float(s.t[k + 1] - s.t[k]))
    finally:
        slave.close()
    return out


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", ["NDOB", "FTO_reduced", "GMO"])
def test_low_level_master_equals_analyze_for_observers_reading_the_current_inputs(
        panda_fmus: dict[int, Path], version: int, kind: str) -> None:
    """Velocity family and GMO (their estimate reads the current sample) on fmpy's low-level API, inputs set
    before reading: analyze's estimate on the Panda log to 1e-9."""
    options = AnalyzeOptions(robot="panda", observers=(kind,), plots=False, parquet=False, overlay=False)
    samples = read_samples(PANDA_LOG, options).take(slice(1000, 1400))  # the first collision
    analysis = run_analysis(samples, options)
    ref = analysis.estimates.tau_ext[kind]
    got = _open_loop(panda_fmus[version], version, analysis.samples, kind)
    scale = float(np.abs(ref).max())
    assert scale > 1.0
    assert float(np.abs(got - ref).max()) <= 1e-9 * scale


@pytest.mark.parametrize("version", VERSIONS)
def test_hostile_use_of_the_robot_fmu(panda_fmus: dict[int, Path], version: int) -> None:
    assert hostile_session(str(panda_fmus[version]), version) == 9


def _libasan() -> str | None:
    cc = shutil.which("gcc")
    if cc is None:
        return None
    import subprocess

    res = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True, text=True, check=False)
    path = res.stdout.strip()
    return path if res.returncode == 0 and Path(path).is_absolute() and Path(path).exists() else None


def test_robot_fmu_under_address_and_undefined_sanitizers(tmp_path: Path) -> None:
    """The robot FMU (FMI 3) built with -fsanitize=address,undefined, driven from a Python process with
    libasan preloaded through the hostile session and 200 NDOB steps: no sanitizer report."""
    import subprocess
    import sys

    libasan = _libasan()
    if libasan is None:
        pytest.skip("gcc has no libasan.so to preload")
    from fto_fmi.robots.presets import load_preset

    sys.path.insert(0, str(ROOT / "tools"))
    import build_robot_fmu  # noqa: PLC0415

    flags = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1")
    # FMI 3 only (the FMI 2 glue is the planar FMUs' ASan test's): the robot model and fto_rbd.c are the same
    def build(d: Path) -> None:
        made = build_robot_fmu.build_robot_observer(load_preset("panda").tables, "panda", d, extra_flags=flags,
                                                    versions=(3,))
        (d / "paths.txt").write_text("\n".join(str(Path(p).relative_to(d)) for p in made))

    # compiled once while the sources, the flags and the compiler stay the same (run_cache.built_once)
    d = built_once("asan-robot-observer-panda-fmi3", flags, build)
    paths = [d / rel for rel in (d / "paths.txt").read_text().splitlines()]
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import robot_hostile as t; "
            "print('refused', t.hostile_session(sys.argv[2], 3), flush=True)")
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    res = subprocess.run([sys.executable, "-c", code, str(ROOT / "tests"), *map(str, paths)], capture_output=True,
                         text=True, timeout=600, env=env, check=False)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]
    assert "refused 9" in res.stdout
    assert "runtime error" not in res.stderr and "AddressSanitizer" not in res.stderr
