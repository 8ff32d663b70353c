"""The planar arm in C (fto_arm.c): its terms and the TwoLinkArm plant vs the Python arm (fto_fmi.sim)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from oracle_cache import kept_run

from fto_fmi import core
from fto_fmi.errors import CoreError, ParameterError
from fto_fmi.metrics import rmse
from fto_fmi.observers import compute_terms, make_observer, run_reference
from fto_fmi.observers.terms import terms_by_methods
from fto_fmi.robots.base import Friction
from fto_fmi.robots.planar2 import Planar2Link, Planar2Params
from fto_fmi.sim import CollisionImpulse, PayloadChange, Ramp, Scenario, SimRun, Sine, Step, paper_scenario

PLANT_TOL = 1e-9


def assert_runs_agree(c: SimRun, py: SimRun, tol: float = PLANT_TOL) -> None:
    for key in ("q", "qd", "tau", "tau_d"):
        np.testing.assert_allclose(getattr(c, key), getattr(py, key), rtol=0, atol=tol, err_msg=key)
    for key in ("t", "q", "qd", "tau", "tau_ext_ref"):
        np.testing.assert_allclose(getattr(c.samples, key), getattr(py.samples, key), rtol=0, atol=tol,
                                   err_msg=f"samples.{key}")


def test_noiseless_paper_plant_matches_python(paper_run_noiseless: SimRun) -> None:
    c = core.simulate_arm_c(paper_scenario(), noise=False)
    py = kept_run(__file__, "paper-noiseless", [], lambda: paper_scenario().without_noise().run_python())
    assert_runs_agree(c, py)
    assert_runs_agree(c, paper_run_noiseless)  # the fixture is the C plant too (Scenario.run)
    assert np.abs(paper_run_noiseless.tau_d).max() == 14.0  # the disturbances are really on


@pytest.mark.parametrize("variant", ["collision", "sine_drop_gravity", "sensor_velocity", "other_arm"])
def test_noiseless_plant_variants_match_python(variant: str) -> None:
    base = paper_scenario()
    sc: Scenario
    # Each run ends shortly after its last event (the Python plant costs ~1 ms of CPU per sample): what is
    # compared is every event and the motion, not a longer hold at the end
    if variant == "collision":  # both collisions (1.2 s, 2.6 s, 50 ms) and the end of the move (2 s) inside
        sc = replace(base, duration=3.0,
                     disturbances=(CollisionImpulse(joint=1, peak=4.0, onset=1.2, width=0.05),
                                   CollisionImpulse(joint=0, peak=-6.0, onset=2.6, width=0.05)))
    elif variant == "sine_drop_gravity":  # the sine ends at 2.0 s, the drop at 1.1 s; the step is on to the end
        sc = replace(base, gravity_compensation=True, plant_substeps=3, duration=2.1,
                     disturbances=(Sine(joint=0, amplitude=2.0, frequency=3.0, start=0.4, end=2.0),
                                   Ramp(joint=1, amplitude=-3.0, start=0.5, end=1.1, drop=True),
                                   Step(joint=1, amplitude=1.5, start=1.3)))
    elif variant == "sensor_velocity":
        sc = replace(base, noise=replace(base.noise, velocity="sensor"), duration=2.0)
    else:  # the move (1.5 s), every paper disturbance (0.8-1.8 s) and 0.2 s of hold
        sc = replace(base, arm=Planar2Params(l1=0.7, l2=0.4, m1=1.2, m2=0.6, g0=9.81), dt=2e-3,
                     pid_bandwidth=15.0, move_time=1.5, q_end=(1.0, 0.3), duration=2.0)
    py = kept_run(__file__, f"variant-{variant}", [variant], lambda: sc.without_noise().run_python())
    assert_runs_agree(core.simulate_arm_c(sc, noise=False), py)


def test_pid_gains_from_bandwidth_match_python() -> None:
    sc = paper_scenario()
    py = sc.controller()
    c = core.pid_gains_c(sc)
    assert c == {"kp": py.kp.tolist(), "kd": py.kd.tolist(), "ki": py.ki.tolist()}


@pytest.mark.parametrize("with_friction", [False, True])
def test_c_arm_terms_match_python_model(with_friction: bool, paper_run: SimRun) -> None:
    friction = Friction.of(2, fc=[0.4, 0.25], fv=[0.2, 0.1]) if with_friction else None
    params = Planar2Params(l1=0.6, l2=0.35, m1=0.9, m2=0.4, g0=9.81)
    robot = Planar2Link(params, friction)
    s = paper_run.samples
    py = terms_by_methods(robot, s.t, s.q, s.qd, s.tau)  # the NumPy model (compute_terms runs the C arm)
    c = core.arm_terms_c(s.t, s.q, s.qd, s.tau, params, friction)
    for key in ("p", "tau_p", "tau_a", "M", "Minv"):
        np.testing.assert_allclose(getattr(c, key), getattr(py, key), rtol=1e-13, atol=1e-13, err_msg=key)
    np.testing.assert_allclose(np.einsum("nij,njk->nik", c.M, c.Minv), np.broadcast_to(np.eye(2), c.M.shape),
                               atol=1e-12)


def test_observer_on_c_terms_equals_python_pipeline(paper_run: SimRun) -> None:
    """What the FtoObserver FMU computes without Python (C terms + C core) vs the Python path."""
    s = paper_run.samples
    c_terms = core.arm_terms_c(s.t, s.q, s.qd, s.tau)
    py_terms = terms_by_methods(paper_scenario().robot(), s.t, s.q, s.qd, s.tau)
    for name in ("FTO", "GMO", "NDOB", "FTO_reduced"):
        obs = make_observer(name, 2)
        np.testing.assert_allclose(core.run(obs, c_terms), run_reference(obs, py_terms), rtol=0, atol=1e-9)


def test_noise_statistics_and_seeding() -> None:
    sc = paper_scenario()
    a = core.simulate_arm_c(sc, seed=7)
    b = core.simulate_arm_c(sc, seed=7)
    c = core.simulate_arm_c(sc, seed=8)
    assert np.array_equal(a.samples.tau, b.samples.tau) and np.array_equal(a.samples.q, b.samples.q)
    assert not np.array_equal(a.samples.tau, c.samples.tau)
    n_q = (a.samples.q - a.q).ravel()
    n_tau = (a.samples.tau - a.tau).ravel()  # 8002 deviates each: the variance is within ~1.6 % (1 sd)
    assert np.var(n_tau) == pytest.approx(sc.noise.tau_var, rel=0.08)
    assert np.var(n_q) == pytest.approx(sc.noise.q_var, rel=0.08)
    assert abs(np.mean(n_tau)) < 4 * math.sqrt(sc.noise.tau_var / n_tau.size)
    assert abs(np.corrcoef(n_tau[:-2:2], n_tau[2::2])[0, 1]) < 0.06  # successive samples independent


def test_noisy_c_plant_gives_the_python_reproduction_rmse() -> None:
    """Different noise streams, same variances: the FTO and GMO RMSE land within 10 % of Python's."""
    sc = paper_scenario()
    robot = sc.robot()
    for name in ("FTO", "GMO"):
        obs = make_observer(name, 2)
        got, want = [], []
        for seed in (0, 1):
            for run, sink in ((core.simulate_arm_c(sc, seed=seed), got), (sc.run(seed=seed), want)):
                est = core.run(obs, compute_terms(robot, run.samples, ["momentum"]))
                sink.append(rmse(est, run.tau_d, None))
        np.testing.assert_allclose(np.mean(got, axis=0), np.mean(want, axis=0), rtol=0.10)


def test_unsupported_and_bad_plant_parameters() -> None:
    sc = paper_scenario()
    with pytest.raises(ParameterError, match="the C plant has no PayloadChange disturbance"):
        core.simulate_arm_c(replace(sc, disturbances=(PayloadChange(lambda q: q * 0, start=1.0),)))
    with pytest.raises(CoreError, match="dt must be finite and > 0 s"):
        core.simulate_arm_c(replace(sc, dt=-1e-3))
    with pytest.raises(CoreError, match="l2 must be finite and > 0 m"):
        core.simulate_arm_c(replace(sc, arm=Planar2Params(l2=math.nan)))
    with pytest.raises(CoreError, match="ramp profile 0 needs finite start < end"):
        core.simulate_arm_c(replace(sc, disturbances=(Ramp(joint=0, amplitude=1.0, start=1.0, end=1.0),)))
    with pytest.raises(CoreError, match="input is not finite"):
        core.arm_terms_c(np.zeros(1), np.array([[0.0, np.nan]]), np.zeros((1, 2)), np.zeros((1, 2)))
