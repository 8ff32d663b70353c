"""Hostile use of the FMUs never crashes the host: error status and a logged message, instance still usable
after reset. The same cases in C under AddressSanitizer + UBSan (tests/test_fmu_asan_driver.c)."""

from __future__ import annotations

import os
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from fmu_support import ROOT, Slave, built_fmus, load_tool
from run_cache import built_once


@pytest.fixture(scope="module")
def fmus():
    return built_fmus()


def _fails(slave, fn, *args, match, **kwargs):
    before = len(slave.errors())
    with pytest.raises(FMICallException):
        fn(*args, **kwargs)
    new = slave.errors()[before:]
    assert new, "no error message was logged"
    assert any(match in m for m in new), new


@pytest.mark.parametrize("version", (2, 3))
def test_wrong_calls_and_bad_values_give_error_and_message(fmus, version):
    s = Slave("FtoObserver", version).instantiate()
    step_fn, set_real = ("fmi2DoStep", "fmi2SetReal") if version == 2 else ("fmi3DoStep", "fmi3SetFloat64")
    _fails(s, s.do_step, 0.0, 1e-3, match=f"{step_fn}: not allowed in instantiated")
    _fails(s, s.set, alpha=0.4, match=f"{set_real}: alpha = 0.40000000000000002 is out of range")
    _fails(s, s.set, K2=[1e4, 0.0], match="K2 = 0 is out of range (> 0")
    _fails(s, s.set, observer=42, match="observer = 42 is out of range")
    _fails(s, s.set, tau_ext=[1.0, 1.0], match="tau_ext is an output")
    if version == 2:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
    else:
        s.fmu.enterInitializationMode(startTime=0.0)
    _fails(s, s.set, q=[float("nan"), 0.0], match="is not finite; value rejected")
    _fails(s, s.set, tau=[0.0, float("inf")], match="is not finite")
    s.set(observer="FTO_reduced", alpha=0.5)  # in the table's range, outside the observer's (0.5, 1]
    _fails(s, s.fmu.exitInitializationMode, match="alpha")
    _fails(s, s.do_step, 0.0, 1e-3, match="not allowed in error")
    s.fmu.reset()
    s.initialize(0.0, q=[0.1, 0.2])
    _fails(s, s.set, alpha=0.8, match="cannot be set in step mode")
    s.set(threshold=[1.0, 1.0])  # tunable: allowed
    _fails(s, s.do_step, 0.0, 0.0, match="step size > 0")
    _fails(s, s.do_step, 0.25, 1e-3, match="but the FMU is at t = 0")
    s.do_step(0.0, 1e-3)
    s.fmu.terminate()
    _fails(s, s.set, q=[0.0, 0.0], match="cannot be set in terminated")
    _fails(s, s.do_step, 1e-3, 1e-3, match="not allowed in terminated")
    assert s.get("tau_ext").shape == (2,)  # still readable
    s.fmu.freeInstance()


@pytest.mark.parametrize("version", (2, 3))
def test_arm_rejects_a_step_that_is_not_whole_samples(fmus, version):
    s = Slave("TwoLinkArm", version).instantiate()
    s.initialize(0.0)
    _fails(s, s.do_step, 0.0, 1.5e-3, match="not a whole number of samples")
    s.do_step(0.0, 2e-3)  # refused arguments leave the instance usable
    s.fmu.reset()
    s.initialize(0.0, dt=5e-4)
    s.do_step(0.0, 1.5e-3)  # 3 samples of 0.5 ms
    s.close()


@pytest.mark.parametrize("version", (2, 3))
def test_many_instances_at_once(fmus, version):
    slaves = [Slave("FtoObserver", version, name=f"i{k}").instantiate() for k in range(64)]
    for k, s in enumerate(slaves):
        s.initialize(0.0, observer=1 + k % 7, q=[0.0, 0.3])
        s.do_step(0.0, 1e-3)
    for s in slaves[::-1]:
        s.close()
    assert all(not s.errors() for s in slaves)


@pytest.mark.parametrize("version", (2, 3))
def test_a_state_from_another_model_is_refused(fmus, version):
    arm = Slave("TwoLinkArm", version).instantiate()
    arm.initialize(0.0)
    data = arm.serialize(arm.get_state())
    obs = Slave("FtoObserver", version).instantiate()
    obs.initialize(0.0)
    _fails(obs, obs.deserialize, data,
           match="fmi2DeSerializeFMUstate: " if version == 2 else "fmi3DeserializeFMUState: ")
    arm_state = arm.get_state()
    _fails(obs, obs.set_state, arm_state, match=f"fmi{version}SetFMU{'s' if version == 2 else 'S'}tate: "
           "not a state of FtoObserver")
    _fails(obs, obs.serialize, arm_state, match=f"fmi{version}SerializeFMU{'s' if version == 2 else 'S'}tate: "
           "not a state of FtoObserver")
    arm.free_state(arm_state)
    obs.do_step(0.0, 1e-3)  # still fine
    arm.close()
    obs.close()


@lru_cache(maxsize=1)
def _sanitizers_work() -> bool:
    cc = os.environ.get("CC", "gcc")
    with tempfile.TemporaryDirectory(prefix="fto-asan-probe-") as tmp_name:
        tmp = Path(tmp_name)
        src = tmp / "probe.c"
        src.write_text("int main(void) { return 0; }\n")
        try:
            res = subprocess.run([cc, "-fsanitize=address,undefined", str(src), "-o", str(tmp / "probe")],
                                 capture_output=True, timeout=120, check=False)
            return res.returncode == 0 and subprocess.run([str(tmp / "probe")], timeout=60).returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            return False


@pytest.mark.parametrize(("model", "version"),
                         [("FtoObserver", 2), ("FtoObserver", 3), ("TwoLinkArm", 2), ("TwoLinkArm", 3)])
def test_hostile_driver_under_address_and_undefined_sanitizers(model, version):
    build = load_tool("build_fmu")
    gen = load_tool("gen_fmu_sources")
    if not _sanitizers_work():
        pytest.skip("the C compiler has no working -fsanitize=address,undefined")
    flags = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g",
             "-O1", f"-DDRIVER_FMI={version}"] + (["-DDRIVER_ARM"] if model == "TwoLinkArm" else [])

    def compile_driver(d: Path) -> None:
        gen.generate(d / "gen")
        build.compile_library(model, version, d / "gen", d / "driver", extra_flags=flags, shared=False,
                              extra_sources=[ROOT / "tests" / "test_fmu_asan_driver.c"])

    # compiled once while the sources, the flags and the compiler stay the same (run_cache.built_once)
    exe = built_once(f"asan-hostile-{model}-fmi{version}", flags, compile_driver) / "driver"
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300, env=env, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.startswith("driver ok "), res.stdout
    assert int(res.stdout.split()[2]) > (5 if model == "TwoLinkArm" else 50)
