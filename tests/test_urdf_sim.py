"""The simulated 7-DOF Panda: collision ground truth through Jᵀ F, estimates, and the sample-log tool."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from fto_fmi.errors import ParameterError  # noqa: E402
from fto_fmi.logs.mcap_io import read_mcap  # noqa: E402
from fto_fmi.pipeline import build_observers, estimate  # noqa: E402
from fto_fmi.robots.select import robot_from_args  # noqa: E402
from fto_fmi.robots.urdf import URDFRobot  # noqa: E402
from fto_fmi.sim import SimRun  # noqa: E402
from fto_fmi.sim.nlink import LinkCollision, panda_collision_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ONSETS = {"panda_link5": 1.2, "panda_link3": 2.3}
WIDTH = 0.05


@pytest.fixture(scope="module")
def panda_run() -> SimRun:
    return panda_collision_scenario().run(seed=0)


@pytest.fixture(scope="module")
def panda() -> URDFRobot:
    return panda_collision_scenario().robot()  # type: ignore[return-value]


def _point_jacobian_fd(robot: URDFRobot, q: np.ndarray, link: str, point: np.ndarray) -> np.ndarray:
    """∂(world position of the point)/∂q by central differences of pinocchio's frame placement."""
    fid = robot.model.getFrameId(link)

    def pos(qq: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(robot.model, robot.data, qq)
        placement = robot.data.oMf[fid]
        return placement.rotation @ point + placement.translation

    h = 1e-6
    cols = []
    for j in range(robot.n):
        e = np.zeros(robot.n)
        e[j] = h
        cols.append((pos(q + e) - pos(q - e)) / (2 * h))
    return np.stack(cols, axis=1)


def test_collision_truth_is_jacobian_transpose_force(panda_run: SimRun, panda: URDFRobot) -> None:
    t, tau_d = panda_run.samples.t, panda_run.tau_d
    k = int(np.argmin(np.abs(t - (1.2 + WIDTH / 2))))  # the pulse's peak on panda_link5
    J = _point_jacobian_fd(panda, panda_run.q[k], "panda_link5", np.zeros(3))
    np.testing.assert_allclose(tau_d[k], J.T @ np.array([-30.0, 20.0, 20.0]), atol=1e-6)
    off = np.ones(len(t), dtype=bool)
    for onset in ONSETS.values():
        off &= ~((t >= onset) & (t < onset + WIDTH))
    assert np.abs(tau_d[off]).max() == 0.0 and np.abs(tau_d).max() > 5.0
    # a force on link 5's origin (on joint 5's axis) cannot load joints 5..7
    assert np.abs(tau_d[(t >= 1.2) & (t < 1.25), 4:]).max() < 1e-9


def test_link_collision_with_offset_point_matches_finite_differences(panda: URDFRobot) -> None:
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.4, 0.6])
    point = np.array([0.02, -0.01, 0.1])
    np.testing.assert_allclose(
        panda.point_jacobian(q, "panda_link6", point),
        _point_jacobian_fd(panda, q, "panda_link6", point),
        atol=1e-8,
    )
    with pytest.raises(ParameterError, match="panda_link5"):
        LinkCollision("panda_link9", (1.0, 0.0, 0.0), onset=0.0, robot=panda)


def test_fto_finds_both_collisions_on_the_panda(panda_run: SimRun, panda: URDFRobot) -> None:
    s = panda_run.samples
    est = estimate(s, panda, build_observers(["FTO"], 7), backend="reference").tau_ext["FTO"]
    ref = s.tau_ext_ref
    assert ref is not None
    for onset in ONSETS.values():
        win = (s.t >= onset) & (s.t < onset + 0.1)
        j = int(np.argmax(np.abs(ref[win]).max(axis=0)))
        true_peak, est_peak = np.abs(ref[win, j]).max(), np.abs(est[win, j]).max()
        assert est_peak == pytest.approx(true_peak, rel=0.15)
        lag = s.t[win][np.argmax(np.abs(est[win, j]))] - s.t[win][np.argmax(np.abs(ref[win, j]))]
        assert 0.0 <= lag < 0.015
    quiet = (s.t > 0.3) & (s.t < 1.15)
    assert np.sqrt(np.mean((est[quiet] - ref[quiet]) ** 2)) < 0.3  # noise only, no model bias


def test_panda_log_tool_round_trip_with_current_effort(tmp_path: Path, panda_run: SimRun) -> None:
    """The tool's MCAP (effort as motor current + parameter file) gives the torque run's estimates."""
    out = tmp_path / "panda.mcap"
    subprocess.run(
        [sys.executable, str(ROOT / "tools" / "make_panda_log.py"), "--out", str(out), "--effort", "current"],
        check=True,
        capture_output=True,
        timeout=300,
    )
    assert out.stat().st_size < 3_000_000
    samples = read_mcap(out)
    assert len(samples) == len(panda_run.samples)
    robot = robot_from_args(samples=samples, params=str(out.with_suffix(".params.toml")))
    assert isinstance(robot, URDFRobot)
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert set(robot.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    obs = build_observers(["FTO"], 7)
    from_log = estimate(samples, robot, obs, backend="reference").tau_ext["FTO"]
    in_memory = estimate(
        panda_run.samples, panda_collision_scenario().robot(), obs, backend="reference"
    ).tau_ext["FTO"]
    np.testing.assert_allclose(from_log, in_memory, atol=1e-6)


def test_joint_torque_profiles_on_the_panda() -> None:
    """The n-DOF scenario takes the joint-torque profiles too; the plant responds to them."""
    from dataclasses import replace

    from fto_fmi.sim import Step

    base = panda_collision_scenario()
    quiet = replace(base, duration=0.3, disturbances=())
    pushed = replace(quiet, disturbances=(lambda r: Step(joint=5, amplitude=2.0, start=0.1),))
    a, b = quiet.run(seed=1), pushed.run(seed=1)
    t = b.samples.t
    assert np.all(b.tau_d[t >= 0.1, 5] == 2.0) and np.all(b.tau_d[t < 0.1] == 0.0)
    assert np.all(a.tau_d == 0.0)
    np.testing.assert_array_equal(a.q[t <= 0.1], b.q[t <= 0.1])  # same noise, same motion until the push
    assert np.abs(a.q[-1, 5] - b.q[-1, 5]) > 1e-4  # the push moves joint 6 off its track
