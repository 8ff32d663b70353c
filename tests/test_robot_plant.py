"""The n-joint C plant (fmu/src/fto_plant_n.c) against its oracle, the Python plant (fto_fmi/sim/arm.py on
pinocchio's ABA and Jacobians): same scenario, noise off, short runs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from oracle_cache import kept_run

pin = pytest.importorskip("pinocchio")

from fto_fmi.errors import ParameterError  # noqa: E402
from fto_fmi.robots.presets import load_preset  # noqa: E402
from fto_fmi.robots.urdf import URDFRobot  # noqa: E402
from fto_fmi.sim import PayloadChange, Step  # noqa: E402
from fto_fmi.sim.arm import Noise  # noqa: E402
from fto_fmi.sim.nlink import LinkCollision, LinkPayload, NLinkScenario, panda_collision_scenario  # noqa: E402

#: Agreement of the two plants, noise off. Both integrate the same RK4 steps of the same formulas; their
#: rigid-body terms agree to ~1e-12 (C vs pinocchio, tests/test_rbd.py) and the tracking loop is stable, so
#: the records differ by rounding amplified by the loop: measured ~1e-15 rad and ~2e-11 N·m over 0.5 s.
#: Tolerances 1e-10 rad / 1e-8 N·m leave a margin for other CPUs and libm versions.
Q_TOL, TAU_TOL = 1e-10, 1e-8


@pytest.fixture(scope="module")
def oracle_robot() -> URDFRobot:
    return load_preset("panda", backend="pinocchio")  # type: ignore[no-any-return]


def _scenario(**kw: object) -> NLinkScenario:
    base = replace(panda_collision_scenario(), duration=0.5, move_time=0.6, noise=Noise())
    dist = (
        lambda r: LinkCollision("panda_link5", (-30.0, 20.0, 20.0), onset=0.15, robot=r),
        lambda r: LinkCollision("panda_link3", (0.0, -30.0, 0.0), onset=0.3, point=(0.0, 0.0, 0.1), robot=r),
        lambda r: LinkPayload("panda_link7", 1.5, start=0.2, end=0.45, point=(0.0, 0.0, 0.1), robot=r),
        lambda r: Step(joint=2, amplitude=1.0, start=0.1, end=0.4),
    )
    return replace(base, disturbances=dist, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("controller", ["computed_torque", "pid"])
def test_c_plant_matches_the_python_plant(controller: str, oracle_robot: URDFRobot) -> None:
    sc = _scenario(controller=controller)
    c = sc.run()
    py = kept_run(__file__, f"panda-{controller}", [controller], lambda: sc.run(robot=oracle_robot, plant="python"))
    assert c.samples.t.shape == py.samples.t.shape == (501,)
    np.testing.assert_allclose(c.q, py.q, rtol=0, atol=Q_TOL)
    np.testing.assert_allclose(c.qd, py.qd, rtol=0, atol=Q_TOL * 1e3)  # rad/s: q over dt
    np.testing.assert_allclose(c.tau, py.tau, rtol=0, atol=TAU_TOL)
    np.testing.assert_allclose(c.tau_d, py.tau_d, rtol=0, atol=TAU_TOL)
    np.testing.assert_allclose(c.samples.tau, py.samples.tau, rtol=0, atol=TAU_TOL)
    # every disturbance is in the record: the collisions, the payload, the joint step
    t = c.samples.t
    assert np.abs(c.tau_d[(t >= 0.15) & (t < 0.2)]).max() > 5.0
    assert np.all(c.tau_d[(t >= 0.1) & (t < 0.15), 2] == 1.0)
    assert np.abs(c.tau_d[(t >= 0.45) & (t < 0.5)]).max() == 0.0
    assert np.abs(c.tau_d[(t >= 0.36) & (t < 0.4), 0:6]).max() > 0.5  # the payload's weight alone
    assert np.abs(c.q[-1] - c.q[0]).max() > 0.1  # it moved


def test_payload_is_its_weight_through_the_jacobian(oracle_robot: URDFRobot) -> None:
    sc = _scenario()
    run = sc.run()
    k = int(np.searchsorted(run.samples.t, 0.4))  # only the payload (and no step) acts at 0.4 s
    J = oracle_robot.point_jacobian(run.q[k], "panda_link7", (0.0, 0.0, 0.1))
    np.testing.assert_allclose(run.tau_d[k], J.T @ np.array([0.0, 0.0, -9.81 * 1.5]), atol=1e-9)


def test_c_plant_noise_is_seeded_with_the_requested_variance() -> None:
    sc = replace(panda_collision_scenario(), duration=1.0, noise=Noise(q_var=1e-8, tau_var=0.04))
    a, b, c = sc.run(seed=3), sc.run(seed=3), sc.run(seed=4)
    np.testing.assert_array_equal(a.samples.tau, b.samples.tau)
    assert not np.array_equal(a.samples.tau, c.samples.tau)
    n_tau = (a.samples.tau - a.tau).ravel()
    n_q = (a.samples.q - a.q).ravel()
    # 7007 deviates each: the sample standard deviation is within ~3 % of σ at 3 sigma of its spread
    assert np.std(n_tau) == pytest.approx(0.2, rel=0.03) and abs(np.mean(n_tau)) < 0.01
    assert np.std(n_q) == pytest.approx(1e-4, rel=0.03)
    # encoder-style velocity: the backward difference of the noisy position
    np.testing.assert_allclose(a.samples.qd[1:], np.diff(a.samples.q, axis=0) / sc.dt, rtol=1e-12, atol=1e-9)


def test_shipped_scenario_runs_on_the_c_plant_by_default() -> None:
    run = panda_collision_scenario().run(seed=0)
    assert run.samples.source == "scenario:panda_collision:seed0" and len(run.samples) == 3001
    t = run.samples.t
    on = (t >= 1.2) & (t < 1.25) | (t >= 2.3) & (t < 2.35)
    assert np.abs(run.tau_d[~on]).max() == 0.0 and np.abs(run.tau_d[on]).max() > 5.0


def test_c_plant_errors_are_one_line(oracle_robot: URDFRobot) -> None:
    sc = panda_collision_scenario()
    with pytest.raises(ParameterError, match="C plant has no PayloadChange"):
        replace(sc, disturbances=(lambda r: PayloadChange(lambda q: q, start=0.1),)).run()
    with pytest.raises(ParameterError, match="acts on joint 9"):
        replace(sc, disturbances=(lambda r: Step(joint=9, amplitude=1.0, start=0.1),)).run()
    with pytest.raises(ParameterError, match="needs the robot's C tables"):
        sc.run(robot=oracle_robot)
    with pytest.raises(ParameterError, match="plant must be 'c' or 'python'"):
        sc.run(plant="matlab")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="dt must be finite and > 0"):
        replace(sc, dt=-1.0).run()
    with pytest.raises(ParameterError, match="mass must be finite"):
        replace(sc, disturbances=(lambda r: LinkPayload("panda_link7", -1.0, start=0.0, robot=r),)).run()


def test_c_plant_matches_the_python_plant_on_a_random_12_joint_urdf() -> None:
    """Any URDF robot: a random 12-joint chain (revolute, continuous and prismatic joints, random axes) in its
    generic scenario (fto_fmi.sim.nlink.robot_scenario), collisions moved into the short run."""
    from test_rbd import random_urdf

    from fto_fmi.sim.nlink import robot_scenario

    text = random_urdf(12, seed=3)
    c_robot = URDFRobot.from_xml(text, backend="c", name="chain12")
    pin_robot = URDFRobot.from_xml(text, backend="pinocchio", name="chain12")
    sc = robot_scenario("chain12", c_robot)
    assert [type(make(c_robot)).__name__ for make in sc.disturbances] == ["LinkCollision", "LinkCollision"]
    sc = replace(sc, duration=0.4, move_time=0.5, noise=Noise(), disturbances=tuple(
        (lambda r, m=make: replace(m(r), onset=m(r).onset - 1.1, robot=r)) for make in sc.disturbances))
    c = sc.run(robot=c_robot)
    py = kept_run(__file__, "chain12", [text], lambda: sc.run(robot=pin_robot, plant="python"))
    assert np.abs(c.tau_d).max() > 1.0 and np.abs(c.q[-1] - c.q[0]).max() > 0.05
    np.testing.assert_allclose(c.q, py.q, rtol=0, atol=Q_TOL)
    np.testing.assert_allclose(c.tau, py.tau, rtol=0, atol=TAU_TOL * 10)  # 12 joints, larger torques
    np.testing.assert_allclose(c.tau_d, py.tau_d, rtol=0, atol=TAU_TOL)


def test_c_plant_noise_is_the_two_link_plants_stream() -> None:
    """One seed, one stream: the n-joint plant's generator (fto_rng.c) draws the TwoLinkArm's deviates
    (fto_arm.c), in the same order (position noise joint by joint, sample by sample)."""
    from fto_fmi.core import simulate_arm_c
    from fto_fmi.sim import paper_scenario

    sd = 1e-4
    two = simulate_arm_c(replace(paper_scenario(), duration=0.1, noise=Noise(q_var=sd**2)), seed=5)
    seven = replace(panda_collision_scenario(), duration=0.03, noise=Noise(q_var=sd**2)).run(seed=5)
    a = ((two.samples.q - two.q) / sd).ravel()
    b = ((seven.samples.q - seven.q) / sd).ravel()
    assert a.size == 202 and b.size == 217
    np.testing.assert_allclose(b[:202], a, rtol=0, atol=1e-7)  # q ~ 1 rad: the deviates recovered to ~1e-12/sd
    assert np.std(a) == pytest.approx(1.0, abs=0.2)
