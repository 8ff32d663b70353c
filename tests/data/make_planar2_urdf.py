"""Write tests/data/planar2.urdf: the paper's point-mass 2-link arm (fto_fmi.robots.Planar2Params defaults).

The arm moves in the vertical x–z plane (pinocchio's gravity is −z). Both joints turn about −y, so that
q = 0 points the link along +x (horizontal) and a positive angle lifts it: the planar model's convention
(angles from the horizontal). Each link's mass is a point (zero rotational inertia) at the link's end.

    .venv/bin/python tests/data/make_planar2_urdf.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fto_fmi.atomic import write_text_atomic
from fto_fmi.robots.planar2 import Planar2Params


def planar2_urdf(p: Planar2Params) -> str:
    """The URDF text of the point-mass arm with link lengths l1, l2 (m) and masses m1, m2 (kg)."""

    def link(name: str, mass: float, x: float) -> str:
        inertial = (
            ""
            if mass == 0
            else (
                f'    <inertial>\n      <origin xyz="{x!r} 0 0" rpy="0 0 0"/>\n'
                f'      <mass value="{mass!r}"/>\n'
                '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n'
            )
        )
        return f'  <link name="{name}">\n{inertial}  </link>\n'

    def joint(name: str, parent: str, child: str, x: float) -> str:
        return (
            f'  <joint name="{name}" type="revolute">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    <origin xyz="{x!r} 0 0" rpy="0 0 0"/>\n'
            '    <axis xyz="0 -1 0"/>\n    <limit lower="-6.3" upper="6.3" effort="1000" velocity="100"/>\n'
            "  </joint>\n"
        )

    return (
        '<?xml version="1.0"?>\n<!-- made by tests/data/make_planar2_urdf.py: the paper\'s point-mass '
        '2-link arm -->\n<robot name="planar2">\n'
        + link("base", 0.0, 0.0)
        + link("link1", p.m1, p.l1)
        + link("link2", p.m2, p.l2)
        + joint("joint1", "base", "link1", 0.0)
        + joint("joint2", "link1", "link2", p.l1)
        + "</robot>\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("planar2.urdf"))
    args = parser.parse_args()
    write_text_atomic(args.out, planar2_urdf(Planar2Params()))


if __name__ == "__main__":
    main()
