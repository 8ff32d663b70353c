"""The simulated arm: energy conservation, tracking, seeded noise, disturbance profiles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from oracle_cache import kept_run

from fto_fmi.errors import ParameterError
from fto_fmi.robots import Planar2Link
from fto_fmi.sim import (
    CollisionImpulse,
    Disturbances,
    Noise,
    PayloadChange,
    Ramp,
    Sine,
    Step,
    get_scenario,
    paper_scenario,
    simulate,
)


def energy(robot: Planar2Link, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Kinetic + potential energy (J) of the point-mass arm; V = θ₄ sin q₁ + θ₅ sin(q₁ + q₂)."""
    _, _, _, t4, t5 = robot.params.theta()
    kinetic = 0.5 * np.einsum("ki,kij,kj->k", qd, robot.mass_matrix(q), qd)
    return kinetic + t4 * np.sin(q[:, 0]) + t5 * np.sin(q[:, 0] + q[:, 1])


def test_free_arm_conserves_energy() -> None:
    robot = Planar2Link()
    run = kept_run(__file__, "free-arm", [], lambda: simulate(  # the Python plant's run, kept (oracle_cache)
        robot, duration=3.0, dt=1e-3, q0=np.array([0.3, 0.2]), qd0=np.array([1.0, -2.0]),
        noise=Noise(velocity="sensor")))
    e = energy(robot, run.q, run.qd)
    swing = np.ptp(run.qd)
    assert swing > 5  # it really swings
    assert np.abs(e - e[0]).max() < 1e-6 * (abs(e[0]) + 1)


@pytest.mark.parametrize("gravity_compensation, bound", [(False, 0.1), (True, 0.02)])
def test_pid_tracks_the_quintic(gravity_compensation: bool, bound: float) -> None:
    """Stated tracking error with no disturbance: < 0.1 rad in motion (paper PID, measured 0.077 rad),
    < 0.02 rad with gravity compensation; < 1e-4 rad once held at q_e."""
    scen = replace(paper_scenario().without_noise(), disturbances=(), gravity_compensation=gravity_compensation)
    run = scen.run()
    q_ref, _, _ = scen.trajectory()(run.samples.t)
    assert np.abs(run.q - q_ref).max() < bound
    assert np.abs(run.q[-1] - np.asarray(scen.q_end)).max() < 1e-4


def test_noise_is_seeded_and_has_the_stated_variance() -> None:
    scen = paper_scenario()
    a, b, c = scen.run(seed=3), scen.run(seed=3), scen.run(seed=4)
    assert np.array_equal(a.samples.q, b.samples.q) and np.array_equal(a.samples.tau, b.samples.tau)
    assert not np.array_equal(a.samples.q, c.samples.q)
    tau_noise = a.samples.tau - a.tau
    assert abs(tau_noise.var() / scen.noise.tau_var - 1) < 0.1
    q_noise = a.samples.q - a.q
    assert abs(q_noise.var() / scen.noise.q_var - 1) < 0.1
    assert a.samples.tau_ext_ref is not None and np.array_equal(a.samples.tau_ext_ref, a.tau_d)


def test_paper_disturbances_have_the_stated_windows() -> None:
    run = paper_scenario().without_noise().run()
    t, d = run.samples.t, run.tau_d
    assert np.all(d[(t >= 1.0) & (t < 1.8), 0] == 5.5) and np.all(d[(t < 1.0) | (t >= 1.8), 0] == 0)
    assert np.all(d[t <= 0.8, 1] == 0) and np.all(d[t >= 1.6, 1] == 14.0)
    mid = np.argmin(np.abs(t - 1.2))
    assert d[mid, 1] == pytest.approx(7.0)


def test_profiles() -> None:
    t = np.array([0.0, 0.5, 1.0, 1.025, 1.05, 2.0])
    q = np.zeros((len(t), 2))
    dist = Disturbances(2, [Sine(0, 2.0, 1.0, start=0.0, end=1.0), CollisionImpulse(1, 3.0, onset=1.0, width=0.05),
                           Ramp(0, 1.0, 1.0, 2.0, drop=True)])
    out = dist(t, q, q)
    assert out[1, 0] == pytest.approx(0.0, abs=1e-12)  # sin(π)
    assert out[3, 1] == pytest.approx(3.0) and out[4, 1] == 0.0 and out[5, 0] == 0.0
    payload = PayloadChange(lambda q: np.ones(np.shape(q)), start=1.0)
    load = Disturbances(2, [payload])(t, q, q)
    assert np.all(load[t < 1.0] == 0) and np.all(load[t >= 1.0] == -1.0)
    assert Disturbances(2, [Step(0, 1.0, 0.0)]).describe()[0]["end"] is None


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ParameterError, match="joint 5"):
        Disturbances(2, [Step(5, 1.0, 0.0)])
    with pytest.raises(ParameterError, match="q_var"):
        Noise(q_var=-1.0)
    with pytest.raises(ParameterError, match="unknown scenario"):
        get_scenario("moon")
    with pytest.raises(ParameterError, match="dt > 0"):
        simulate(Planar2Link(), duration=1.0, dt=0.0, q0=np.zeros(2))
