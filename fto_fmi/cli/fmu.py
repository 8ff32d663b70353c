"""``fto-fmi fmu``: build the FMUs, or print their variables.

``fmu build [--out DIR] [--force]`` compiles FtoObserver and TwoLinkArm as FMI 2.0 and FMI 3.0 co-simulation
FMUs (four ``.fmu`` files, default ``fmu/dist``) from the C sources and the variable table of the source
checkout (``tools/build_fmu.py``; needs gcc). ``fmu build --robot NAME`` or ``--urdf FILE [--robot-params
FILE]`` compiles that robot's FMUs instead: the observer ``FtoObserver_<robot>-fmi2.fmu``/``-fmi3.fmu`` and the
plant ``Arm_<robot>-fmi2.fmu``/``-fmi3.fmu`` (``tools/build_robot_fmu.py``; n joints, the C rigid-body terms
over the robot's tables; the plant's defaults are the robot's scenario, ``panda_collision`` for the Panda).
``fmu variables`` prints the variable table (Markdown).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from ..errors import CoreError, ParameterError
from ._common import add_result_options, emit, not_stdout

ROOT = Path(__file__).resolve().parents[2]


def _tool(name: str) -> ModuleType:
    """A build script of the checkout's tools/ (the FMU sources live in the checkout, not the package)."""
    path = ROOT / "tools" / f"{name}.py"
    if not path.exists():
        raise CoreError(f"{path} is missing: building FMUs needs the fto-fmi source checkout "
                        "(git clone, then pip install -e .)")
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``fmu`` with its ``build`` and ``variables`` actions."""
    p = sub.add_parser("fmu", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="fmu_action", metavar="ACTION", required=True)
    b = actions.add_parser("build", help="compile the four FMUs")
    b.add_argument("-o", "--out", type=Path, default=ROOT / "fmu" / "dist",
                   help="output directory (default fmu/dist)")
    b.add_argument("--force", action="store_true", help="rebuild even if the FMUs are up to date")
    b.add_argument("--robot", metavar="NAME",
                   help="build the observer and plant FMUs of this robot preset (panda, ur5)")
    b.add_argument("--urdf", help="build the observer and plant FMUs of the robot in this URDF file")
    b.add_argument("--robot-params", help="robot parameter file (TOML: friction, motor data) for --robot/--urdf")
    add_result_options(b, "the paths of the FMUs built")
    b.set_defaults(func=run_build)
    v = actions.add_parser("variables", help="print the FMU variables table (Markdown)")
    v.set_defaults(func=run_variables)


def run_build(args: argparse.Namespace) -> int:
    """Build into ``args.out``; print the FMU paths."""
    not_stdout(args.out)
    build = _tool("build_fmu")
    if args.robot is not None or args.urdf is not None:
        return _build_robot(args, build)
    if args.robot_params is not None:
        raise ParameterError("--robot-params needs --robot or --urdf")
    try:
        paths = build.build(Path(args.out), force=bool(args.force))
    except build.BuildError as exc:
        raise CoreError(str(exc)) from None
    _print_paths(args, paths)
    return 0


def _print_paths(args: argparse.Namespace, paths: list[Path]) -> None:
    emit(args, "\n".join(map(str, paths)), {"fmus": [str(p) for p in paths]})


def _build_robot(args: argparse.Namespace, build: ModuleType) -> int:
    """The observer and plant FMUs of one URDF robot (its tables compiled in)."""
    from ..robots.select import robot_from_args
    from ..sim.nlink import robot_scenario

    robot = robot_from_args(robot=args.robot, urdf=args.urdf, params=args.robot_params)
    tables = getattr(robot, "tables", None)
    if tables is None:
        raise ParameterError(f"{args.robot or args.urdf}: the robot has no C tables (a joint is not 1-DoF "
                             "revolute/prismatic, or more than 16 joints); no FMU can be built for it")
    name = args.robot.strip().lower() if args.robot else Path(args.urdf).stem
    scenario = robot_scenario(name, robot)
    try:
        paths = _tool("build_robot_fmu").build_robot(tables, name, Path(args.out), scenario,
                                                     source=str(getattr(robot, "source", "")))
    except build.BuildError as exc:
        raise CoreError(str(exc)) from None
    _print_paths(args, paths)
    return 0


def run_variables(args: argparse.Namespace) -> int:
    """Print every model's variables (name, causality, type, unit, default, description)."""
    print(_tool("gen_fmu_sources").readme_table(_tool("gen_fmu_sources").load_table()), end="")
    return 0
