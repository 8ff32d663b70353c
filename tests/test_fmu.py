"""The four FMUs: validation, descriptions generated from the one table, agreement with the Python fast path,
FMU state round trips."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from fmu_support import MODELS, VERSIONS, Slave, built_fmus, load_tool, run_observer_open_loop

from fto_fmi.block import load_table
from fto_fmi.observers import OBSERVERS, make_observer, observer_class
from fto_fmi.pipeline import estimate
from fto_fmi.sim import paper_scenario

ALL = [(m, v) for m in MODELS for v in VERSIONS]
KINDS = list(OBSERVERS)


@pytest.fixture(scope="module")
def fmus():
    return built_fmus()


@pytest.mark.parametrize(("model", "version"), ALL)
def test_validate_fmu_reports_no_problem(fmus, model, version):
    assert validate_fmu(str(fmus[(model, version)])) == []


@pytest.mark.parametrize(("model", "version"), ALL)
def test_fmu_layout_and_description_come_from_the_table(fmus, model, version):
    gen = load_tool("gen_fmu_sources")
    table = load_table()
    mdl = table.models[model]
    with zipfile.ZipFile(fmus[(model, version)]) as zf:
        names = set(zf.namelist())
        text = zf.read("modelDescription.xml").decode()
    build = load_tool("build_fmu")
    assert f"binaries/{build.PLATFORM[version]}/{model}{build.LIB_SUFFIX}" in names
    for src in gen.model_sources(mdl, version):
        assert f"sources/{src}" in names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    expected = (gen.fmi2_model_description if version == 2 else gen.fmi3_model_description)(mdl, table)
    assert text == expected  # generated, not hand-kept
    root = ET.fromstring(text)
    cs = root.find("CoSimulation")
    assert cs is not None and cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert cs.get("canGetAndSetFMUstate" if version == 2 else "canGetAndSetFMUState") == "true"
    assert cs.get("canSerializeFMUstate" if version == 2 else "canSerializeFMUState") == "true"


@pytest.mark.parametrize(("model", "version"), ALL)
def test_every_table_variable_is_in_the_fmu_with_unit_and_start(fmus, model, version):
    md = fmpy.read_model_description(str(fmus[(model, version)]))
    mdl = load_table().models[model]
    by_name = {v.name: v for v in md.modelVariables}
    for var in mdl.variables:
        names = var.fmi2_names() if version == 2 else [var.name]
        for e, name in enumerate(names):
            mv = by_name[name]
            assert mv.causality == var.causality
            if var.type == "Float64":
                assert mv.unit == var.unit and mv.unit
            if var.causality != "output":
                start = np.array([{"true": 1.0, "false": 0.0}.get(tok, tok) for tok in str(mv.start).split()],
                                 dtype=float)
                want = np.array(var.start[e:e + 1] if version == 2 else var.start, dtype=float)
                np.testing.assert_array_equal(start, want)
            if version == 3 and var.size > 1:
                assert [int(d.start) for d in mv.dimensions] == [var.size]
    n_scalars = sum(v.size for v in mdl.variables)
    assert len(md.modelVariables) == (n_scalars if version == 2 else len(mdl.variables) + 1)  # + time


def test_table_defaults_match_the_reference_observers_and_the_paper_scenario():
    table = load_table()
    obs = table.models["FtoObserver"]
    kind = obs.var("observer")
    assert kind.items == tuple(KINDS)
    for name in KINDS:
        cls = observer_class(name)
        slots = {g: v for v in obs.variables for k, g in v.gain.items() if k == name}
        assert sorted(slots) == list(range(len(cls.gains)))  # every gain slot has exactly one variable
        for g, (gname, spec) in enumerate(cls.gains.items()):
            var = slots[g]
            assert var.start == (spec.default,) * 2, (name, gname)
            assert var.unit.replace(".", "·").replace("2", "²").replace("3", "³") in (
                spec.unit, spec.unit.replace("(N·m·s)^½/s", "sqrt(N·m·s)/s")), (name, gname)
    assert obs.var("alpha").start == (observer_class("FTO").alpha_default,)
    sc = paper_scenario()
    arm = table.models["TwoLinkArm"]
    assert arm.var("q_start").start == tuple(sc.q_start)
    assert arm.var("q_end").start == tuple(sc.q_end)
    assert arm.var("dt").start == (sc.dt,)
    assert arm.var("substeps").start == (sc.plant_substeps,)
    assert arm.var("move_time").start == (sc.move_time,)
    assert arm.var("pid_bandwidth").start == (sc.pid_bandwidth,)
    assert arm.var("q_var").start == (sc.noise.q_var,)
    assert arm.var("tau_var").start == (sc.noise.tau_var,)
    for name in ("l1", "l2", "m1", "m2", "g0"):
        assert arm.var(name).start == (getattr(sc.arm, name),)
        assert obs.var(name).start == (getattr(sc.arm, name),)
    step, ramp = sc.disturbances
    assert arm.var("step_amplitude").start[step.joint] == step.amplitude
    assert (arm.var("step_start").start[step.joint], arm.var("step_end").start[step.joint]) == (step.start, step.end)
    assert arm.var("ramp_amplitude").start[ramp.joint] == ramp.amplitude
    assert (arm.var("ramp_start").start[ramp.joint], arm.var("ramp_end").start[ramp.joint]) == (ramp.start, ramp.end)


def _fmi_inputs(samples, version):
    if version == 2:
        names, cols = [], []
        for key in ("q", "qd", "tau"):
            for j in range(2):
                names.append(f"{key}[{j + 1}]")
                cols.append(getattr(samples, key)[:, j])
        return np.rec.fromarrays([samples.t, *cols], names=["time", *names])
    dt = np.dtype([("time", float), ("q", float, (2,)), ("qd", float, (2,)), ("tau", float, (2,))])
    sig = np.zeros(len(samples), dtype=dt)
    sig["time"] = samples.t
    for key in ("q", "qd", "tau"):
        sig[key] = getattr(samples, key)
    return sig


def _assert_close(a, b, rel=1e-12):
    scale = max(np.max(np.abs(b)), 1e-300)
    assert np.max(np.abs(a - b)) <= rel * scale, np.max(np.abs(a - b)) / scale


@pytest.mark.parametrize("version", VERSIONS)
def test_simulate_fmu_equals_the_python_fast_path_on_the_paper_signals(fmus, paper_run, version):
    samples = paper_run.samples
    sc = paper_scenario()
    fto = make_observer("FTO", 2, **sc.observers["FTO"])
    ref = estimate(samples, sc.robot(), [fto], backend="core").tau_ext["FTO"]
    res = fmpy.simulate_fmu(str(fmus[("FtoObserver", version)]), stop_time=float(samples.t[-1]),
                            output_interval=float(samples.t[1] - samples.t[0]),
                            input=_fmi_inputs(samples, version),
                            output=["tau_ext[1]", "tau_ext[2]"] if version == 2 else ["tau_ext"])
    np.testing.assert_array_equal(res["time"], samples.t)
    got = np.column_stack([res["tau_ext[1]"], res["tau_ext[2]"]]) if version == 2 else res["tau_ext"]
    _assert_close(got, ref)
    # and it is a real estimate: it tracks the disturbance
    assert np.sqrt(np.mean((got - samples.tau_ext_ref) ** 2)) < 1.0


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", KINDS)
def test_every_observer_in_the_fmu_equals_the_core_and_the_reference(fmus, paper_run, version, kind):
    samples = paper_run.samples.take(slice(0, 1500))  # through the disturbance onsets
    obs = make_observer(kind, 2)
    ref_core = estimate(samples, paper_scenario().robot(), [obs], backend="core").tau_ext[kind]
    ref_np = estimate(samples, paper_scenario().robot(), [obs], backend="reference").tau_ext[kind]
    slave = Slave("FtoObserver", version).instantiate()
    try:
        got = run_observer_open_loop(slave, samples.t, samples.q, samples.qd, samples.tau, observer=kind)
    finally:
        slave.close()
    assert slave.errors() == []
    _assert_close(got, ref_core)
    _assert_close(got, ref_np, rel=1e-8)  # the NumPy oracle: same maths, other summation order


@pytest.mark.parametrize("version", VERSIONS)
def test_fmi2_and_fmi3_give_the_same_outputs_with_variable_step_sizes(fmus, paper_run, version):
    s = paper_run.samples
    idx = np.unique(np.r_[0, np.cumsum(np.tile([1, 3, 2, 7], 200))])  # jittered sample times
    idx = idx[idx < len(s)]
    sub = s.take(idx)
    obs = make_observer("FTO", 2)
    ref = estimate(sub, paper_scenario().robot(), [obs], max_step=1e-3).tau_ext["FTO"]
    slave = Slave("FtoObserver", version).instantiate()
    try:
        got = run_observer_open_loop(slave, sub.t, sub.q, sub.qd, sub.tau, max_step=1e-3)
    finally:
        slave.close()
    _assert_close(got, ref)


def _drive(slave, model, steps, t0, dt=1e-3, k0=0):
    rows = []
    for k in range(steps):
        if model == "FtoObserver":
            x = k0 + k
            slave.set(q=[0.1 * np.sin(x * 0.01), 0.7 + 0.05 * x * 1e-3], qd=[np.cos(x * 0.01), 0.05],
                      tau=[2.0 + np.sin(x * 0.03), -1.0])
        slave.do_step(t0 + k * dt, dt)
        out = ("tau_ext", "p_hat") if model == "FtoObserver" else ("q", "qd", "tau", "tau_d")
        rows.append(np.concatenate([slave.get(name) for name in out]))
    return np.array(rows)


@pytest.mark.parametrize(("model", "version"), ALL)
def test_get_set_and_serialized_state_round_trip(fmus, model, version):
    slave = Slave(model, version).instantiate()
    try:
        slave.initialize(0.0, **({"observer": "STA"} if model == "FtoObserver" else {}))
        _drive(slave, model, 50, 0.0)
        state = slave.get_state()
        first = _drive(slave, model, 200, 0.05, k0=50)
        slave.set_state(state)
        again = _drive(slave, model, 200, 0.05, k0=50)
        np.testing.assert_array_equal(again, first)
        data = slave.serialize(state)
        restored = slave.deserialize(data)
        slave.set_state(restored)
        third = _drive(slave, model, 200, 0.05, k0=50)
        np.testing.assert_array_equal(third, first)
        assert not np.array_equal(first[0], first[-1])  # the outputs do move
        slave.free_state(state)
        slave.free_state(restored)
    finally:
        slave.close()
    assert slave.errors() == []


@pytest.mark.parametrize(("model", "version"), ALL)
def test_the_fmu_sources_rebuild_the_binary(fmus, model, version, tmp_path):
    """sources/ is self-contained: compiling what the description lists (FMI 2 SourceFiles, FMI 3
    buildDescription.xml) with only sources/ and the FMI headers on the include path gives a working binary
    with the same outputs as the shipped one."""
    import hashlib
    import shutil
    import subprocess

    from run_cache import built_once

    build = load_tool("build_fmu")
    fmu = Path(fmus[(model, version)])

    def compile_sources(out: Path) -> None:
        d = out / "fmu"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
        if version == 2:
            root = ET.parse(d / "modelDescription.xml").getroot()
            files = [f.get("name") for f in root.iter("File")]
            opts = ["-std=c99", "-O2", "-ffp-contract=off"]
        else:
            root = ET.parse(d / "sources" / "buildDescription.xml").getroot()
            fs = root.find("BuildConfiguration/SourceFileSet")
            files = [f.get("name") for f in fs.iter("SourceFile")]
            opts = ["-std=c99", *fs.get("compilerOptions", "").split()]
        cmd = [build.CC, *opts, *build.WARNINGS, "-fPIC", "-shared", f"-I{d / 'sources'}",
               f"-I{build.fmi_include_dir()}", *[str(d / "sources" / f) for f in files], "-o",
               str(out / "rebuilt.so"), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        assert res.returncode == 0, res.stderr
        shutil.rmtree(d)

    # compiled once per content of the .fmu (and the project's sources and compiler: run_cache.built_once)
    lib = built_once(f"fmu-sources-{model}-fmi{version}", [hashlib.sha256(fmu.read_bytes()).hexdigest()],
                     compile_sources) / "rebuilt.so"
    d = tmp_path / "fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(d)
    shipped = d / "binaries" / build.PLATFORM[version] / f"{model}{build.LIB_SUFFIX}"
    shutil.copy(lib, shipped)  # the binary built from sources/ in place of the shipped one
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", d)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    a = fmpy.simulate_fmu(str(fmus[(model, version)]), stop_time=0.5, output_interval=1e-3)
    b = fmpy.simulate_fmu(str(rebuilt), stop_time=0.5, output_interval=1e-3)
    assert a.dtype == b.dtype and len(a) == len(b) == 501
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name])


def test_cli_builds_the_fmus_and_prints_the_table(tmp_path, capsys):
    from fto_fmi.cli import main

    assert main(["fmu", "build", "--out", str(tmp_path / "dist")]) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(p.rsplit("/", 1)[-1] for p in printed) == sorted(
        f"{m}-fmi{v}.fmu" for m in MODELS for v in VERSIONS)
    assert all(validate_fmu(p) == [] for p in printed)
    assert main(["fmu", "variables"]) == 0
    text = capsys.readouterr().out
    assert "| `tau_ext[2]` | output | Float64 | N.m |" in text and "**TwoLinkArm**" in text


@pytest.mark.parametrize("version", VERSIONS)
def test_arm_noise_seed_and_start_values_through_simulate_fmu(fmus, version):
    path = str(fmus[("TwoLinkArm", version)])
    q = "q[1]" if version == 2 else "q"

    def run(**start):
        return fmpy.simulate_fmu(path, stop_time=0.3, output_interval=1e-3, start_values=start)[q]

    a, b, c = run(seed=3), run(seed=3), run(seed=4)
    np.testing.assert_array_equal(a, b)              # equal seeds give equal runs
    assert not np.array_equal(a, c)                  # other seeds other noise
    quiet = run(seed=3, q_var=0.0, tau_var=0.0)
    assert 0 < np.max(np.abs(a - quiet)) < 1e-3      # the noise is small against the motion
    obs = fmpy.simulate_fmu(str(fmus[("FtoObserver", version)]), stop_time=0.01, output_interval=1e-3,
                            start_values={"observer": 6, **({"Y[1]": 5.0} if version == 2 else {"Y": [5.0, 5.0]})},
                            output=["observer", "Y[1]" if version == 2 else "Y"])
    assert len(obs) == 11 and set(obs["observer"]) == {6}
    assert np.all(np.asarray(obs["Y[1]" if version == 2 else "Y"]) == 5.0)
