"""The plant FMU Arm_panda (``fto-fmi fmu build --robot panda``): validation, variables, its defaults running
the ``panda_collision`` scenario, its parameters, and the closed loop Arm_panda → FtoObserver_panda on fmpy's
low-level API (FMI 2 and 3) and in libcosim (FMI 2), scored against the Python study of the same scenario.
Runs are short (1.5 s: the first collision at 1.2 s and its release)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from run_cache import built_once

pytest.importorskip("pinocchio")
fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402
from fmu_support import ROOT, closed_loop, robot_fmus, unzipped_path, variables_of  # noqa: E402
from oracle_cache import kept_run  # noqa: E402
from robot_hostile import plant_hostile_session  # noqa: E402

from fto_fmi.metrics import rmse  # noqa: E402
from fto_fmi.observers import make_observer  # noqa: E402
from fto_fmi.pipeline import estimate  # noqa: E402
from fto_fmi.robots.presets import load_preset  # noqa: E402
from fto_fmi.sim.arm import Noise, SimRun  # noqa: E402
from fto_fmi.sim.nlink import LinkPayload, panda_collision_scenario  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="building FMUs needs gcc")

VERSIONS = (2, 3)
DURATION = 1.5  # s
STEPS = int(round(DURATION / 1e-3)) + 1
PLANT, OBSERVER = "Arm_panda", "FtoObserver_panda"
SCORE = (0.1, DURATION)  # s: the RMSE window (the first 0.1 s is the observers' start)


@pytest.fixture(scope="module")
def fmus() -> dict[tuple[str, int], Path]:
    return robot_fmus()


@pytest.fixture(scope="module")
def scenario():  # noqa: ANN201
    return replace(panda_collision_scenario(), duration=DURATION)


@pytest.fixture(scope="module")
def c_run(scenario) -> SimRun:  # noqa: ANN001
    """The scenario on the C plant (what nlink runs): the same record the FMU's defaults give."""
    return scenario.run(seed=0)


def _study(run: SimRun) -> tuple[np.ndarray, np.ndarray]:
    """The Python study: FTO on the record through the analysis pipeline; (estimate, RMSE per joint)."""
    est = estimate(run.samples, load_preset("panda"), [make_observer("FTO", 7)], score_window=SCORE)
    return est.tau_ext["FTO"], _rmse(run.samples.t, est.tau_ext["FTO"], run.tau_d)


def _rmse(t: np.ndarray, est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return rmse(est, truth, (t >= SCORE[0]) & (t <= SCORE[1]))


def _assert_within_study(fmu_rmse: np.ndarray, study_rmse: np.ndarray, truth: np.ndarray) -> None:
    """RMSE per joint within 10 % of the Python study's where the collision loads the joint (|τ_d| > 1 N·m:
    the error is mostly the observer's lag, the same in both). Joints 5–7 carry no disturbance here (the force
    acts on link 5's origin, on joint 5's axis): their RMSE (~0.025 N·m) is torque noise through the observer,
    a different noise stream on each side, whose RMSE over 1.4 s of a low-passed estimate spreads by ~10 %
    (measured 5–15 % between the streams): within 25 % there."""
    loaded = np.abs(truth).max(axis=0) > 1.0
    assert loaded[:4].all() and not loaded[4:].any()
    ratio = np.abs(fmu_rmse / study_rmse - 1.0)
    assert np.all(ratio[loaded] < 0.10) and np.all(ratio[~loaded] < 0.25), (fmu_rmse, study_rmse)


@pytest.fixture(scope="module")
def python_study(scenario) -> np.ndarray:  # noqa: ANN001
    """RMSE per joint of the Python study on the Python plant (the oracle, numpy's noise stream; its run kept
    between test runs by :func:`oracle_cache.kept_run`)."""
    return _study(kept_run(__file__, "panda-study", ["seed 0"], lambda: scenario.run(seed=0, plant="python")))[1]


@pytest.mark.parametrize("version", VERSIONS)
def test_arm_fmu_validates_and_has_n_joint_variables(fmus, version: int) -> None:  # noqa: ANN001
    path = str(fmus[(PLANT, version)])
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path)
    assert md.coSimulation.modelIdentifier == PLANT
    assert md.defaultExperiment.stopTime == "3.0" or float(md.defaultExperiment.stopTime) == 3.0
    vars_ = variables_of(md, version)
    for name in ("q", "qd", "tau", "tau_d", "q_start", "q_end"):
        assert len(vars_[name][1]) == 7, name
    assert len(vars_["collision_force"][1]) == 6 and len(vars_["payload_point"][1]) == 3
    assert {"seed", "q_var", "tau_var", "collision_on", "controller", "bandwidth", "payload_mass"} <= set(vars_)
    assert not {"l1", "m1", "g0", "pid_bandwidth", "step_amplitude"} & set(vars_)
    causality = {v.name.split("[")[0]: v.causality for v in md.modelVariables}
    assert {causality[k] for k in ("q", "qd", "tau", "tau_d")} == {"output"}


def _outputs(res: np.ndarray, version: int, key: str) -> np.ndarray:
    return np.column_stack([res[f"{key}[{j}]"] for j in range(1, 8)]) if version == 2 else np.asarray(res[key])


@pytest.mark.parametrize("version", VERSIONS)
def test_arm_fmu_defaults_run_the_panda_scenario(fmus, c_run: SimRun, version: int) -> None:  # noqa: ANN001
    """simulate_fmu with the FMU's start values is the scenario's C run (the same C plant, same noise stream);
    compiled separately, so compared to 1e-12 of the signal's scale rather than bit for bit."""
    res = fmpy.simulate_fmu(str(fmus[(PLANT, version)]), stop_time=DURATION, output_interval=1e-3)
    for key, want in (("q", c_run.samples.q), ("tau", c_run.samples.tau), ("tau_d", c_run.tau_d),
                      ("qd", c_run.samples.qd)):
        got = _outputs(res, version, key)
        assert got.shape == want.shape == (STEPS, 7)
        assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max()), key


def test_arm_fmu_parameters_switch_the_disturbances(fmus, scenario) -> None:  # noqa: ANN001
    """collision_on = false: no disturbance at all; a payload on link 7: its weight through the Jacobian, as
    the C plant under nlink's LinkPayload gives; the noise seed changes the measurements, not the truth."""
    path = str(fmus[(PLANT, 3)])
    quiet = fmpy.simulate_fmu(path, stop_time=0.3, output_interval=1e-3, start_values={"collision_on": False})
    assert np.abs(np.asarray(quiet["tau_d"])).max() == 0.0
    start = {"collision_on": False, "payload_mass": 2.0, "payload_body": 7, "payload_point": [0.0, 0.0, 0.1],
             "payload_start": 0.1, "q_var": 0.0, "tau_var": 0.0}
    loaded = fmpy.simulate_fmu(path, stop_time=0.3, output_interval=1e-3, start_values=start)
    sc = replace(scenario, duration=0.3, noise=Noise(), disturbances=(
        lambda r: LinkPayload("panda_link7", 2.0, start=0.1, point=(0.0, 0.0, 0.1), robot=r),))
    want = sc.run()
    np.testing.assert_allclose(np.asarray(loaded["tau_d"]), want.tau_d, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(loaded["q"]), want.samples.q, rtol=0, atol=1e-12)
    assert np.abs(want.tau_d[-1]).max() > 1.0 and np.all(want.tau_d[:100] == 0.0)
    a = fmpy.simulate_fmu(path, stop_time=0.05, output_interval=1e-3, start_values={"seed": 7})
    b = fmpy.simulate_fmu(path, stop_time=0.05, output_interval=1e-3)
    assert not np.array_equal(np.asarray(a["tau"]), np.asarray(b["tau"]))
    pid = fmpy.simulate_fmu(path, stop_time=0.5, output_interval=1e-3, start_values={"controller": 2})
    q = np.asarray(pid["q"])
    assert np.all(np.isfinite(q)) and np.abs(q[-1] - q[0]).max() > 0.01  # the PID moves it along


@pytest.mark.parametrize("version", VERSIONS)
def test_low_level_closed_loop_matches_the_python_study(c_run: SimRun, python_study: np.ndarray,
                                                        version: int) -> None:
    """Arm_panda → FtoObserver_panda on fmpy's low-level API: the estimate is the Python study's on the C
    plant's record (the same noise stream) to 1e-9, and its RMSE per joint within 10 % of the Python study on
    the Python plant (another noise stream; see _assert_within_study)."""
    rec = closed_loop(version, STEPS, models=(PLANT, OBSERVER))
    np.testing.assert_array_equal(rec["tau_d"], c_run.tau_d)
    ref, ref_rmse = _study(c_run)
    assert np.abs(rec["tau_ext"] - ref).max() <= 1e-9 * np.abs(ref).max()
    fmu_rmse = _rmse(rec["t"], rec["tau_ext"], rec["tau_d"])
    np.testing.assert_allclose(fmu_rmse, ref_rmse, rtol=1e-9)
    _assert_within_study(fmu_rmse, python_study, c_run.tau_d)
    assert not np.allclose(rec["q"], c_run.q, atol=1e-12)  # the outputs are the measured, noisy ones


def test_libcosim_closed_loop_matches_the_python_study(fmus, c_run: SimRun, python_study: np.ndarray) -> None:  # noqa: ANN001
    """The same loop in libcosim (libcosimpy, FMI 2): 21 connections by value reference, 1 ms steps."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    vr_arm = variables_of(unzipped_path(fmus[(PLANT, 2)])[1], 2)
    vr_obs = variables_of(unzipped_path(fmus[(OBSERVER, 2)])[1], 2)
    ex = CosimExecution.from_step_size(1_000_000)  # 1 ms in ns
    arm = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmus[(PLANT, 2)]), instance_name="arm"))
    obs = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmus[(OBSERVER, 2)]), instance_name="observer"))
    for name in ("q", "qd", "tau"):
        for a, b in zip(vr_arm[name][1], vr_obs[name][1], strict=True):
            assert ex.connect_real_variables(arm, a, obs, b) == 0
    series = CosimObserver.create_time_series(buffer_size=STEPS + 10)
    assert ex.add_observer(series)
    for j in range(7):
        series.start_time_series(obs, vr_obs["tau_ext"][1][j], CosimVariableType.REAL)
        series.start_time_series(arm, vr_arm["tau_d"][1][j], CosimVariableType.REAL)
    assert ex.simulate_until((STEPS - 1) * 1_000_000)
    out = {}
    for key, slave, vrs in (("tau_ext", obs, vr_obs), ("tau_d", arm, vr_arm)):
        cols = []
        for j in range(7):
            _, steps, values = series.time_series_real_samples(slave, vrs[key][1][j], from_step=0,
                                                               sample_count=STEPS)
            cols.append(np.array(values))
        out[key] = np.column_stack(cols)
    k = np.array(steps)
    assert len(k) >= STEPS - 1 and k[0] == 0 and np.all(np.diff(k) == 1)
    np.testing.assert_array_equal(out["tau_d"], c_run.tau_d[k])
    _assert_within_study(_rmse(k * 1e-3, out["tau_ext"], out["tau_d"]), python_study, c_run.tau_d)


@pytest.mark.parametrize("version", VERSIONS)
def test_hostile_use_of_the_arm_fmu(fmus, version: int) -> None:  # noqa: ANN001
    assert plant_hostile_session(str(fmus[(PLANT, version)]), version) == 12


def test_arm_fmu_under_address_and_undefined_sanitizers(tmp_path: Path) -> None:
    """Arm_panda (FMI 3) built with -fsanitize=address,undefined, driven through the hostile session from a
    Python process with libasan preloaded: no sanitizer report."""
    from test_robot_fmu import _libasan

    libasan = _libasan()
    if libasan is None:
        pytest.skip("gcc has no libasan.so to preload")
    sys.path.insert(0, str(ROOT / "tools"))
    import build_robot_fmu  # noqa: PLC0415

    from fto_fmi.sim.nlink import robot_scenario

    robot = load_preset("panda")
    flags = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1")
    def build(d: Path) -> None:
        made = build_robot_fmu.build_robot_plant(robot.tables, "panda", d, robot_scenario("panda", robot),
                                                 extra_flags=flags, versions=(3,))
        (d / "paths.txt").write_text("\n".join(str(Path(p).relative_to(d)) for p in made))

    # compiled once while the sources, the flags and the compiler stay the same (run_cache.built_once)
    d = built_once("asan-arm-panda-fmi3", flags, build)
    paths = [d / rel for rel in (d / "paths.txt").read_text().splitlines()]
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import robot_hostile as t; "
            "print('refused', t.plant_hostile_session(sys.argv[2], 3), flush=True)")
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    res = subprocess.run([sys.executable, "-c", code, str(ROOT / "tests"), *map(str, paths)], capture_output=True,
                         text=True, timeout=600, env=env, check=False)
    assert res.returncode == 0, res.stdout + res.stderr[:3000]
    assert "refused 12" in res.stdout
    assert "runtime error" not in res.stderr and "AddressSanitizer" not in res.stderr


def _readme_robot_section() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## An FMU for your robot")
    return text[start:text.index("\n## ", start + 5)]


def test_readme_closed_loop_example_runs_and_prints_what_it_says(fmus, capsys) -> None:  # noqa: ANN001
    """The README's Arm_panda → FtoObserver_panda loop (3 s, seed 1) prints the RMSE the README quotes, which
    is the Python study's on the scenario's C run with that seed."""
    import re

    section = _readme_robot_section()
    code = next(b for b in re.findall(r"```python\n(.*?)```", section, re.S) if "Arm_panda-fmi3" in b)
    exec(compile(code.replace("fmu/dist/", f"{fmus[(PLANT, 3)].parent}/"), "README.md", "exec"), {})
    printed = capsys.readouterr().out.strip()
    assert f"prints `{printed}`" in section
    values = np.array([float(x) for x in printed.split("[", 1)[1].split("]", 1)[0].split()])
    run = panda_collision_scenario().run(seed=1)
    est = estimate(run.samples, load_preset("panda"), [make_observer("FTO", 7)]).tau_ext["FTO"]
    np.testing.assert_allclose(values, rmse(est, run.tau_d), atol=0.005 + 1e-9)


def test_arm_fmu_of_a_random_12_joint_urdf_runs_its_scenario(tmp_path: Path) -> None:
    """``fmu build --urdf``'s plant for a robot of no preset (a random 12-joint chain with revolute,
    continuous and prismatic joints): its defaults run the robot's generic scenario as the C plant does."""
    from test_rbd import random_urdf

    from fto_fmi.robots.urdf import URDFRobot
    from fto_fmi.sim.nlink import robot_scenario

    sys.path.insert(0, str(ROOT / "tools"))
    import build_robot_fmu  # noqa: PLC0415

    robot = URDFRobot.from_xml(random_urdf(12, seed=3), name="chain12")
    scenario = robot_scenario("chain12", robot)
    (path,) = build_robot_fmu.build_robot_plant(robot.tables, "chain12", tmp_path, scenario, versions=(3,))
    assert path.name == "Arm_chain12-fmi3.fmu" and validate_fmu(str(path)) == []
    res = fmpy.simulate_fmu(str(path), stop_time=1.3, output_interval=1e-3)
    want = replace(scenario, duration=1.3).run(seed=0)
    for key, ref in (("q", want.samples.q), ("tau", want.samples.tau), ("tau_d", want.tau_d)):
        got = np.asarray(res[key])
        assert got.shape == ref.shape == (1301, 12)
        assert np.abs(got - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), key
    assert np.abs(want.tau_d).max() > 1.0  # the first collision (1.2 s) is in the run
