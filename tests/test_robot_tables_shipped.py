"""The robot presets' shipped C tables (``fto_fmi/data/robot_tables_<preset>.json``, written by
``tools/gen_robot_tables.py``) are what the presets' URDFs give through pinocchio now, so they cannot drift
from example-robot-data; the Panda scenario's C plant on them is its plant on the URDF robot; and ``sim-arm``'s
Panda starts without importing pinocchio."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.errors import ParameterError
from fto_fmi.robots.shipped import SHIPPED_PRESETS, shipped_tables, tables_file_name, urdf_tables
from fto_fmi.sim.nlink import panda_collision_scenario

pytest.importorskip("pinocchio", reason="the check against the URDFs needs the 'urdf' extra (pinocchio)")

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = ("parent", "kind", "axis", "rot", "trans", "mass", "com", "inertia", "gravity", "fc", "fv", "effort_gain")


def assert_same_tables(have, want) -> None:  # noqa: ANN001
    """Names exactly; numbers to 1e-12 (pinocchio's placements are sin/cos of the URDF's angles: libm may
    differ by an ulp between machines)."""
    assert have.joint_names == want.joint_names
    for key in ARRAYS:
        np.testing.assert_allclose(getattr(have, key), getattr(want, key), rtol=1e-12, atol=1e-12, err_msg=key)
    assert sorted(have.links) == sorted(want.links)
    for name, (body, rot, trans) in want.links.items():
        assert have.links[name][0] == body, name
        np.testing.assert_allclose(have.links[name][1], rot, rtol=1e-12, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(have.links[name][2], trans, rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("preset", SHIPPED_PRESETS)
def test_shipped_tables_are_what_the_urdf_gives_through_pinocchio(preset: str) -> None:
    assert_same_tables(shipped_tables(preset), urdf_tables(preset))


def test_the_tool_finds_a_drifted_file_and_rewrites_it(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import gen_robot_tables
    finally:
        sys.path.remove(str(ROOT / "tools"))
    assert gen_robot_tables.main(["--check"]) == 0  # the shipped files as the tool makes them
    assert gen_robot_tables.main(["--out", str(tmp_path)]) == 0
    panda = tmp_path / tables_file_name("panda")
    assert panda.read_text() == (ROOT / "fto_fmi" / "data" / tables_file_name("panda")).read_text()
    panda.write_text(panda.read_text().replace('"mass": [', '"mass": [1.0e-3, ', 1))
    assert gen_robot_tables.main(["--check", "--out", str(tmp_path)]) == 1


def test_an_unknown_preset_has_no_tables() -> None:
    with pytest.raises(ParameterError, match="robot preset 'kuka' has no shipped tables; presets with tables: "
                                             "panda, ur5"):
        shipped_tables("kuka")


def test_the_panda_plant_on_the_shipped_tables_is_its_plant_on_the_urdf_robot() -> None:
    """1.4 s: the move and the first collision (1.2 s on panda_link5, through the link's Jacobian)."""
    shipped = dataclasses.replace(panda_collision_scenario(), duration=1.4)
    from_urdf = dataclasses.replace(shipped, tables=None)
    a, b = shipped.run(seed=2), from_urdf.run(seed=2)
    for key in ("q", "qd", "tau", "tau_d"):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=0, atol=1e-9, err_msg=key)
    assert np.abs(a.tau_d).max() > 1.0  # the collision is in the record
    pa, pb = shipped.stepped(seed=2), from_urdf.stepped(seed=2)
    for _ in range(1300):
        np.testing.assert_allclose(pa.advance(), pb.advance(), rtol=0, atol=1e-9)


def test_sim_arm_s_panda_starts_without_pinocchio() -> None:
    code = ("import sys\n"
            "from fto_fmi.cli import main\n"
            "rc = main(['sim-arm', '--scenario', 'panda_collision', '--interface', 'virtual', '--duration', '0.01',"
            " '-q'])\n"
            "assert rc == 0, rc\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pinocchio', 'matplotlib', 'dask')))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
