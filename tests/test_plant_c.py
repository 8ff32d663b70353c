"""The simulator on the C plant (fto_fmi/sim/c_plant.py): agreement with the Python plant (the oracle, with
the same noise draws), stepping = batch, the reflexes, the contact and half-sine maths in their one place,
and the paper's values in one source (the C defaults and the FMU table made from the scenario)."""

from __future__ import annotations

import ctypes
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from oracle_cache import kept_run

from fto_fmi import core
from fto_fmi.block import load_table
from fto_fmi.errors import ParameterError
from fto_fmi.sim import CollisionImpulse, SimRun, Step, get_scenario, paper_scenario
from fto_fmi.sim.c_plant import CPlant, evaluate_profiles, simulate_scenario
from fto_fmi.sim.disturbances import Contact, Disturbances, half_sine
from fto_fmi.sim.plant_values import FMU_PARAMETERS, twolink_values
from fto_fmi.sim.scenarios import contact_scenario

ROOT = Path(__file__).resolve().parents[1]

#: C vs Python plant with noise on. Same deviates, same order of operations; what differs is rounding in
#: libm (sin, cos, pow) and NumPy's 2×2 solve vs the C LU: ~1e-16 relative per sample, which the closed
#: loop carries through 4000 samples without growth (the PID and the contact are stable; the worst seen is
#: 2e-12 N·m in τ, whose noise-free part is ≤ 20 N·m). 1e-9 (rad, rad/s, N·m) leaves 500× headroom and is
#: still 10⁵ below the torque noise (σ = 0.1 N·m) that any modelling slip would show as.
PLANT_TOL = 1e-9


def assert_runs_agree(c: SimRun, py: SimRun, tol: float = PLANT_TOL) -> None:
    for key in ("q", "qd", "tau", "tau_d"):
        np.testing.assert_allclose(getattr(c, key), getattr(py, key), rtol=0, atol=tol, err_msg=key)
    for key in ("t", "q", "qd", "tau", "tau_ext_ref"):
        np.testing.assert_allclose(getattr(c.samples, key), getattr(py.samples, key), rtol=0, atol=tol,
                                   err_msg=f"samples.{key}")


@pytest.mark.parametrize("name", ["paper", "collision", "contact"])
def test_scenario_run_on_the_c_plant_agrees_with_the_python_plant_with_noise(name: str) -> None:
    sc = get_scenario(name)
    if name != "paper":
        sc = replace(sc, duration=3.0)  # both collisions (1.2, 2.6 s) and the whole contact are inside
    c = sc.run(seed=5)
    py = kept_run(__file__, f"noisy-{name}", [name, "seed 5"], lambda: sc.run_python(seed=5))
    assert c.samples.source == py.samples.source == f"scenario:{name}:seed5"
    assert (c.samples.tau - c.tau).std() == pytest.approx(0.1, rel=0.05)  # the noise is really on
    assert np.abs(c.tau_d).max() > 3.0  # and so is the disturbance
    assert_runs_agree(c, py)


def test_stepping_plant_equals_the_batch_run_across_noise_chunks() -> None:
    sc = replace(paper_scenario(), duration=0.5)
    batch = simulate_scenario(sc, seed=11)
    plant = CPlant(sc, seed=11, chunk=7)  # deviates drawn 7 samples at a time: the stream must not care
    rows = []
    for k in range(len(batch.samples)):
        if k:
            plant.advance()
        o = plant.out
        rows.append([o.t, *o.q_m, *o.qd_m, *o.tau_m, *o.tau_d, *o.q])
    got = np.array(rows)
    want = np.column_stack([batch.samples.t, batch.samples.q, batch.samples.qd, batch.samples.tau, batch.tau_d,
                            batch.q])
    assert np.array_equal(got, want)  # the same C code on the same machine: bit for bit


def _run_with_reflex(kind: str | None, at: int, steps: int = 3000) -> tuple[np.ndarray, np.ndarray, CPlant]:
    plant = CPlant(contact_scenario(), seed=0)
    force, q = [], []
    for k in range(steps):
        force.append(plant.out.tau_d[0])
        q.append(list(plant.out.q))
        if kind is not None and k == at - 1:
            assert plant.reflex(kind) == at
        plant.advance()
    return np.array(force), np.array(q), plant


def test_retract_backs_out_of_the_obstacle_and_the_force_falls() -> None:
    none, _, _ = _run_with_reflex(None, 0)
    first = int(np.flatnonzero(none)[0])
    at = first + 20  # 20 ms into the contact
    force, q, _ = _run_with_reflex("retract", at)
    assert np.array_equal(force[:at], none[:at])  # identical until the reflex
    assert int(np.argmin(force)) == at  # the push peaks at the reflex's first sample and falls from there
    assert np.all(np.diff(force[at:at + 30]) >= 0)  # ... monotonically, while it lasts
    assert np.all(force[at + 100:] == 0.0) and none[-1] < -50.0  # out of contact; without it: ever harder
    np.testing.assert_allclose(q[-1], contact_scenario().q_start, atol=1e-3)  # back at the start pose


def test_stop_holds_the_measured_pose_and_the_force_stops_rising() -> None:
    none, _, _ = _run_with_reflex(None, 0)
    at = int(np.flatnonzero(none)[0]) + 20
    force, q, plant = _run_with_reflex("stop", at)
    held = q[at]
    # settles back on the pose measured at the reflex (the PID pulls it there against the obstacle's push)
    assert np.abs(q[at:] - held).max() < 0.1 and np.abs(q[-1] - held).max() < 5e-3  # braking from ~1 rad/s
    assert force[at + 300:].min() > 1.5 * force[at] > none[at + 300]  # no longer pushing harder
    with pytest.raises(ParameterError, match="a reflex is already active since sample"):
        plant.reflex("retract")
    with pytest.raises(ParameterError, match="reflex must be one of stop, retract"):
        plant.reflex("dance")


def test_half_sine_and_contact_have_their_closed_forms() -> None:
    t = np.array([0.99, 1.0, 1.0125, 1.025, 1.05, 1.06])
    np.testing.assert_allclose(half_sine(t, 1.0, 0.05), [0, 0, math.sin(math.pi / 4), 1.0, 0, 0], atol=1e-15)
    imp = CollisionImpulse(joint=1, peak=-6.0, onset=1.0, width=0.05)
    np.testing.assert_allclose(Disturbances(2, [imp])(t, np.zeros((6, 2)), np.zeros((6, 2)))[:, 1],
                               -6.0 * half_sine(t, 1.0, 0.05), rtol=0, atol=0)
    c = Contact(joint=0, position=0.5, stiffness=200.0, damping=4.0)
    q = np.array([[0.4, 0], [0.5, 0], [0.6, 0], [0.6, 0], [0.52, 0]])
    qd = np.array([[1.0, 0], [1.0, 0], [1.0, 0], [-30.0, 0], [-1.0, 0]])
    # push max(0, k d + c ḋ) against the penetration d = q - position; none while out of it
    np.testing.assert_allclose(Disturbances(2, [c])(np.zeros(5), q, qd)[:, 0], [0, 0, -24.0, 0.0, -0.0],
                               atol=1e-12)
    below = Contact(joint=1, position=0.2, stiffness=100.0, above=False)
    out = Disturbances(2, [below])(0.0, np.array([0.0, 0.1]), np.zeros(2))
    np.testing.assert_allclose(out, [0.0, 10.0], atol=1e-12)
    with pytest.raises(ParameterError, match="needs stiffness > 0"):
        Contact(joint=0, position=0.0, stiffness=0.0)
    with pytest.raises(ParameterError, match="acts on joint 3, the arm has 2"):
        evaluate_profiles([Step(3, 1.0, 0.0).c_fields()], 2, np.zeros(1), None, None)


def test_c_defaults_and_fmu_start_values_are_the_paper_scenario() -> None:
    gen = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_scenario_c.py"), "--check"],
                         capture_output=True, text=True, timeout=60)
    assert gen.returncode == 0, gen.stderr  # fmu/src/fto_scenario_paper.h is what scenarios.py gives
    lib = core._lib()
    c_paper = core._PlantParams()
    lib.fto_plant_params_paper(ctypes.byref(c_paper))
    ours = core.plant_params(paper_scenario(), seed=0, noise=True)
    diff = ctypes.CDLL(lib._name).fto_plant_params_diff
    diff.restype, diff.argtypes = ctypes.c_char_p, [ctypes.POINTER(core._PlantParams)] * 2
    assert diff(ctypes.byref(c_paper), ctypes.byref(ours)) is None  # every field, profiles included
    table = load_table().models["TwoLinkArm"]
    values = twolink_values(paper_scenario())
    for name in FMU_PARAMETERS:
        assert list(table.var(name).start) == values[name], name
    assert table.var("step_amplitude").start == (5.5, 0.0) and table.var("q_var").start == (7.56e-10 / 10**0.5,)
