"""Robot parameter files (friction, current → torque) and robot selection (presets, --urdf, bag URDF)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from fto_fmi.errors import ParameterError, SampleError  # noqa: E402
from fto_fmi.robots import Planar2Link  # noqa: E402
from fto_fmi.robots.params import current_to_torque, load_params, params_from_mapping  # noqa: E402
from fto_fmi.robots.presets import load_preset  # noqa: E402
from fto_fmi.robots.select import robot_from_args  # noqa: E402
from fto_fmi.robots.urdf import URDFRobot  # noqa: E402
from fto_fmi.samples import JointSamples  # noqa: E402

PLANAR_URDF = Path(__file__).parent / "data" / "planar2.urdf"
UR5 = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

GOOD = """
effort = "current"
[defaults]
fc = 0.5
fv = 0.1
torque_constant = 0.125
gear_ratio = 101
[joints.elbow_joint]
fc = 2.0
torque_constant = 0.1
"""


def _write(tmp_path: Path, text: str, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_parameter_file_gives_friction_and_defaults(tmp_path: Path) -> None:
    params = load_params(_write(tmp_path, GOOD))
    fr = params.friction(UR5)
    assert fr.fc.tolist() == [0.5, 0.5, 2.0, 0.5, 0.5, 0.5]
    assert fr.fv.tolist() == [0.1] * 6  # the joint table inherits the defaults it does not override
    np.testing.assert_allclose(
        params.torque_per_amp(UR5), [0.125 * 101] * 2 + [0.1 * 101] + [0.125 * 101] * 3
    )


@pytest.mark.parametrize(
    "text,fragment",
    [
        ("[defaults]\nfcc = 1.0\n", "unknown key(s) ['fcc']"),
        ("[defaults]\nfc = -1.0\n", "fc must be >= 0"),
        ("[joints.elbow_joint]\ngear_ratio = 0\n", "gear_ratio must be > 0"),
        ('[defaults]\nfv = "high"\n', "fv must be a number"),
        ('effort = "volts"\n', "effort must be"),
        ("frcition = 1\n", "unknown key(s) ['frcition']"),
        ("[defaults\nfc = 1\n", "not valid TOML"),
    ],
)
def test_parameter_file_errors_name_file_and_key(tmp_path: Path, text: str, fragment: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ParameterError) as err:
        load_params(path)
    assert fragment in str(err.value) and str(path) in str(err.value)


def test_parameter_file_naming_an_unknown_joint_names_both_lists(tmp_path: Path) -> None:
    path = _write(tmp_path, "[joints.elbow]\nfc = 1.0\n")
    with pytest.raises(ParameterError) as err:
        load_preset("ur5", params=load_params(path))
    assert "['elbow']" in str(err.value) and "wrist_3_joint" in str(err.value)


def test_missing_parameter_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read robot parameter file"):
        load_params(tmp_path / "nope.toml")


def test_current_effort_is_converted_with_torque_constant_and_gear_ratio(tmp_path: Path) -> None:
    """A UR-style log (effort = motor current, A) gives the same τ_p as the torque log τ = k_t·N·i."""
    params = load_params(_write(tmp_path, GOOD))
    as_current = load_preset("ur5", params=params)
    as_torque = load_preset(
        "ur5",
        params=params_from_mapping(
            {"defaults": {"fc": 0.5, "fv": 0.1}, "joints": {"elbow_joint": {"fc": 2.0}}}
        ),
    )
    rng = np.random.default_rng(0)
    q, qd, amps = rng.normal(0, 1, (100, 6)), rng.normal(0, 1, (100, 6)), rng.normal(0, 2, (100, 6))
    tau = current_to_torque(amps, params.torque_per_amp(UR5))
    assert tau[0, 2] == pytest.approx(amps[0, 2] * 0.1 * 101)
    np.testing.assert_allclose(as_current.tau_p(q, qd, amps), as_torque.tau_p(q, qd, tau), atol=1e-9)
    np.testing.assert_allclose(as_current.tau_a(q, qd, amps), as_torque.tau_a(q, qd, tau), atol=1e-9)
    samples = JointSamples(np.arange(100) * 1e-3, q, qd, amps, UR5)
    converted = params.effort_to_torque(samples)
    np.testing.assert_allclose(converted.tau, tau)
    assert converted.meta["effort_converted"]["from"] == "current"
    assert params_from_mapping({}).effort_to_torque(samples) is samples


# ------------------------------------------------------------------ robot selection
def test_robot_from_args_presets_and_urdf() -> None:
    panda = robot_from_args("panda")
    assert isinstance(panda, URDFRobot) and panda.n == 7
    planar = robot_from_args(urdf=str(PLANAR_URDF))
    assert planar.joint_names == ("joint1", "joint2")
    assert isinstance(robot_from_args(), Planar2Link)
    with pytest.raises(ParameterError, match="panda"):
        robot_from_args("kuka")


def test_robot_from_args_reads_the_bag_robot_description(paper_run) -> None:  # noqa: ANN001
    s = paper_run.samples.take(slice(0, 50))
    with_urdf = JointSamples(
        s.t,
        s.q,
        s.qd,
        s.tau,
        s.joint_names,
        source="bag.mcap",
        meta={"robot_description": PLANAR_URDF.read_text(encoding="utf-8")},
    )
    robot = robot_from_args(samples=with_urdf)
    assert isinstance(robot, URDFRobot) and "robot_description" in robot.source
    np.testing.assert_allclose(
        robot.tau_p(s.q, s.qd, s.tau), Planar2Link().tau_p(s.q, s.qd, s.tau), atol=1e-10
    )
    assert isinstance(robot_from_args("planar2", samples=with_urdf), Planar2Link)  # a named robot wins


def test_robot_from_args_checks_the_log_joints(paper_run) -> None:  # noqa: ANN001
    s = paper_run.samples.take(slice(0, 50))
    with pytest.raises(SampleError) as err:
        robot_from_args("panda", samples=s)
    assert "joint1" in str(err.value) and "panda_joint1" in str(err.value)


def test_params_on_the_planar_preset_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="only URDF robots"):
        robot_from_args("planar2", params=str(_write(tmp_path, GOOD)))


def test_a_description_without_joints_is_a_clear_error(paper_run) -> None:  # noqa: ANN001
    s = paper_run.samples.take(slice(0, 20))
    bare = JointSamples(s.t, s.q, s.qd, s.tau, s.joint_names, source="bag.mcap",
                        meta={"robot_description": '<robot name="two_link"><link name="base"/></robot>'})
    with pytest.raises(ParameterError, match="bag.mcap: /robot_description: the URDF has no movable joint"):
        robot_from_args(samples=bare)
    broken = JointSamples(s.t, s.q, s.qd, s.tau, s.joint_names, source="bag.mcap",
                          meta={"robot_description": "<robot name='x'><joint name='j' type='revolute'>"})
    with pytest.raises(ParameterError, match="not a usable URDF"):
        robot_from_args(samples=broken)
