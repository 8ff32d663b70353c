"""The robot presets' C tables shipped inside the package, so a preset's C plant starts without pinocchio.

``fto_fmi/data/robot_tables_<preset>.json`` holds the tables (:class:`fto_fmi.rbd.RobotTables`, the arrays
the C rigid-body core takes: per joint parent, type, axis, placement; per body mass, centre of mass, inertia;
gravity; link frames) that :func:`fto_fmi.robots.urdf.robot_tables` exports from the preset's URDF through
pinocchio with the default robot parameters (no friction, effort = torque). ``tools/gen_robot_tables.py``
writes them from the URDFs; a test regenerates them and checks them against the shipped files, so they
cannot drift from example-robot-data. Reading one costs a few milliseconds (pinocchio's import and the URDF
parse: about 0.3–0.5 s). Units as in :mod:`fto_fmi.rbd` (m, kg, kg·m², m/s²).
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING

from ..errors import ParameterError

if TYPE_CHECKING:
    from ..rbd import RobotTables

#: Presets whose tables are shipped (the URDF presets of :mod:`fto_fmi.robots.presets`).
SHIPPED_PRESETS = ("panda", "ur5")


def tables_file_name(preset: str) -> str:
    """The data file's name of ``preset``'s tables."""
    return f"robot_tables_{preset}.json"


def shipped_tables(preset: str) -> RobotTables:
    """The shipped C tables of ``preset`` (no pinocchio needed)."""
    from ..rbd import RobotTables

    if preset not in SHIPPED_PRESETS:
        raise ParameterError(f"robot preset {preset!r} has no shipped tables; presets with tables: "
                             f"{', '.join(SHIPPED_PRESETS)}")
    text = resources.files("fto_fmi").joinpath("data", tables_file_name(preset)).read_text(encoding="utf-8")
    return RobotTables.from_json(text)


def urdf_tables(preset: str) -> RobotTables:
    """The C tables of ``preset`` made now from its URDF through pinocchio (what the shipped file must equal;
    needs the ``urdf`` extra)."""
    from .presets import load_preset

    tables = getattr(load_preset(preset), "tables", None)
    if tables is None:
        raise ParameterError(f"robot preset {preset!r}: its URDF gives no C tables")
    return tables  # type: ignore[no-any-return]
