"""The planar 2-link model: structural identities of M, C, G and consistency of τ_p, τ_a with the plant."""

from __future__ import annotations

import numpy as np
import pytest
from oracle_cache import kept_run

from fto_fmi.errors import ParameterError
from fto_fmi.robots import Friction, Planar2Link, Planar2Params
from fto_fmi.sim import Disturbances, Noise, Quintic, Step, simulate
from fto_fmi.sim.controller import PID

RNG = np.random.default_rng(7)


def _random_states(n: int = 64) -> tuple[np.ndarray, np.ndarray]:
    return RNG.uniform(-np.pi, np.pi, (n, 2)), RNG.uniform(-3, 3, (n, 2))


def test_mass_matrix_symmetric_positive_definite() -> None:
    q, _ = _random_states()
    m = Planar2Link().mass_matrix(q)
    assert np.allclose(m, np.swapaxes(m, 1, 2), atol=0)
    assert (np.linalg.eigvalsh(m) > 0).all()


def test_mdot_minus_2c_is_skew_symmetric() -> None:
    robot = Planar2Link(Planar2Params(l1=0.7, l2=0.4, m1=1.3, m2=0.6))
    q, qd = _random_states()
    eps = 1e-6
    mdot = (robot.mass_matrix(q + eps * qd) - robot.mass_matrix(q - eps * qd)) / (2 * eps)
    c = robot.coriolis_matrix(q, qd)
    s = mdot - 2 * c
    assert np.abs(s + np.swapaxes(s, 1, 2)).max() < 1e-8
    assert np.abs(mdot - (c + np.swapaxes(c, 1, 2))).max() < 1e-8


def test_gravity_is_gradient_of_potential() -> None:
    robot = Planar2Link()
    t1, t2, t3, t4, t5 = robot.params.theta()
    q, _ = _random_states()

    def potential(q: np.ndarray) -> np.ndarray:
        return t4 * np.sin(q[..., 0]) + t5 * np.sin(q[..., 0] + q[..., 1])

    eps = 1e-6
    grad = np.stack([(potential(q + eps * e) - potential(q - eps * e)) / (2 * eps) for e in np.eye(2)], -1)
    assert np.abs(grad - robot.gravity(q)).max() < 1e-8


@pytest.mark.parametrize("friction", [Friction.none(2), Friction.of(2, fc=[0.3, 0.1], fv=[0.05, 0.02])])
def test_tau_p_and_tau_a_match_plant_trajectory(friction: Friction) -> None:
    """Along a simulated motion, ṗ = τ_p + τ_d and M q̈ = τ_a + τ_d (derivatives by central differences)."""
    robot = Planar2Link(friction=friction)
    dt = 1e-4
    q0 = np.array([0.0, np.pi / 4])
    ref = Quintic(tuple(q0), (np.pi / 3, np.pi / 2), 0.4)
    # 0.3 s (3001 samples): the move, both steps on and the first off; ~2700-3000 smooth samples. One RK4
    # step per sample: at h = 1e-4 s its error (~h^5) is far below the central differences' (~dt^2) that the
    # 2e-3 bound is about; measured max relative errors 1.178e-3 / 1.199e-3 (no / Coulomb friction) at 1, 2
    # and 4 sub-steps alike (to 0.1 %), at a quarter of the 4 sub-steps' CPU
    run = kept_run(__file__, f"trajectory-coulomb{int(friction.fc.any())}", [repr(friction)], lambda: simulate(
        robot, duration=0.3, dt=dt, q0=q0, reference=ref, controller=PID.from_bandwidth(robot, q0, 20.0),
        disturbances=Disturbances(2, [Step(0, 1.5, 0.2, 0.3), Step(1, -0.7, 0.25)]),
        noise=Noise(velocity="sensor"), plant_substeps=1))
    q, qd, tau, tau_d = run.q, run.qd, run.tau, run.tau_d
    p = robot.momentum(q, qd)
    pdot = (p[2:] - p[:-2]) / (2 * dt)
    qdd = (qd[2:] - qd[:-2]) / (2 * dt)
    inner = slice(1, -1)
    # the torque is held over each sample, so compare at mid-sample where both sides use tau[k]:
    # skip samples next to a torque/disturbance jump (derivatives straddle it) and at zero velocity crossings
    # for Coulomb friction.
    tp = robot.tau_p(q, qd, tau)[inner] + tau_d[inner]
    ta = robot.tau_a(q, qd, tau)[inner] + tau_d[inner]
    mqdd = np.einsum("kij,kj->ki", robot.mass_matrix(q[inner]), qdd)
    jump = np.abs(np.diff(tau, axis=0)).max(1) + np.abs(np.diff(tau_d, axis=0)).max(1)
    smooth = (jump[:-1] < 0.05) & (jump[1:] < 0.05)
    if friction.fc.any():  # Coulomb friction switches inside a sample where q̇ crosses 0
        slow = np.minimum(np.abs(qd[2:]), np.abs(qd[:-2])).min(axis=1) < 0.05
        smooth &= ~slow
    assert smooth.sum() > 2500
    scale = np.abs(tp[smooth]).max()
    assert np.abs(pdot[smooth] - tp[smooth]).max() < 2e-3 * scale
    assert np.abs(mqdd[smooth] - ta[smooth]).max() < 2e-3 * scale


def test_forward_dynamics_inverts_tau_a() -> None:
    robot = Planar2Link(friction=Friction.of(2, 0.2, 0.1))
    q, qd = _random_states()
    tau = RNG.normal(size=q.shape)
    qdd = robot.forward_dynamics(q, qd, tau)
    assert np.allclose(np.einsum("kij,kj->ki", robot.mass_matrix(q), qdd), robot.tau_a(q, qd, tau), atol=1e-12)


@pytest.mark.parametrize("bad", [{"l1": 0.0}, {"m2": -1.0}, {"l2": float("nan")}, {"g0": -9.81}])
def test_bad_arm_parameters_are_rejected(bad: dict[str, float]) -> None:
    with pytest.raises(ParameterError, match="planar2"):
        Planar2Link(Planar2Params(**bad))


def test_bad_friction_is_rejected() -> None:
    with pytest.raises(ParameterError, match="friction"):
        Friction.of(2, fc=[-0.1, 0.0])


def test_record_with_the_arm_joints_in_another_order_is_mapped_by_name(paper_run) -> None:
    """A log listing joint2 before joint1 gives the same estimates as the robot-ordered log."""
    from fto_fmi.observers import make_observer
    from fto_fmi.pipeline import estimate
    from fto_fmi.robots.select import robot_from_args

    swapped = paper_run.samples.reorder(("joint2", "joint1"))
    robot = robot_from_args(samples=swapped)
    assert robot.joint_names == ("joint1", "joint2")
    a = estimate(swapped, robot, [make_observer("FTO", 2)])
    b = estimate(paper_run.samples, Planar2Link(), [make_observer("FTO", 2)])
    assert np.array_equal(a.tau_ext["FTO"], b.tau_ext["FTO"])
    assert a.samples.joint_names == ("joint1", "joint2")
