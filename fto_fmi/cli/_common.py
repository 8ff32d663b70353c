"""Helpers shared by the subcommands: progress bars, observer lists, number lists, output folders."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from ..observers import canonical_name


def progress_bar(total: int | None, desc: str, unit: str = "it", stream: Any = None,
                 enabled: bool | None = None, scale: bool = True) -> Any:
    """A tqdm bar on ``stream`` (stderr by default), disabled unless stdout is a terminal; ``scale``: counts
    with SI prefixes (1.2M samples), else as integers (3/5 seeds)."""
    from tqdm import tqdm  # imported on use: keeps ``--help`` fast

    if enabled is None:
        enabled = sys.stdout.isatty()
    # no monitor thread (it starts even for a disabled bar): a single-threaded CLI may fork its writers
    tqdm.monitor_interval = 0
    return tqdm(total=total, desc=desc, unit=unit, file=stream or sys.stderr, disable=not enabled,
                dynamic_ncols=True, leave=False, unit_scale=scale)


def parse_observers(text: str | None, default: Sequence[str] | None = None) -> tuple[str, ...]:
    """``"fto,eso,gmo"`` → canonical names, in the given order, duplicates dropped (``text`` None: ``default``,
    by default the analysis' observers)."""
    if text is None:
        if default is None:
            from ..analysis.options import DEFAULT_OBSERVERS  # imported on use: keeps other commands' start light

            default = DEFAULT_OBSERVERS
        return tuple(default)
    names: list[str] = []
    for part in text.split(","):
        if not part.strip():
            raise ParameterError(f"--observers {text!r}: an empty name; give names separated by commas")
        canon = canonical_name(part)
        if canon not in names:
            names.append(canon)
    if not names:
        raise ParameterError(f"--observer {text!r} names no observer")
    return tuple(names)


def parse_params(items: Sequence[str] | None, observers: Sequence[str]) -> dict[str, dict[str, object]]:
    """``["FTO.alpha=0.8", "GMO.K=50,80"]`` → {"FTO": {"alpha": 0.8}, "GMO": {"K": [50.0, 80.0]}};
    ``FTO.scheme=implicit`` stays text.

    The observer must be one of ``observers`` (canonical names); values are one number or one per joint.
    The observer checks the parameter's name and range when it is built.
    """
    out: dict[str, dict[str, object]] = {}
    for item in items or ():
        target, sep, value = item.partition("=")
        obs, dot, key = target.partition(".")
        if not (sep and dot and obs.strip() and key.strip()):
            raise ParameterError(f"--param {item!r}: expected OBSERVER.NAME=VALUE, e.g. FTO.alpha=0.8 or "
                                 "GMO.K=50,80")
        name = canonical_name(obs)
        if name not in observers:
            raise ParameterError(f"--param {item!r}: {name} is not among the observers run "
                                 f"({', '.join(observers)}); add it to --observer")
        if key.strip() == "scheme":  # the one text parameter: euler | implicit (the observer checks it)
            out.setdefault(name, {})["scheme"] = value.strip()
            continue
        values = parse_floats(value, f"--param {target.strip()}")
        assert values is not None
        out.setdefault(name, {})[key.strip()] = values[0] if len(values) == 1 else values
    return out


def parse_floats(text: str | None, option: str) -> list[float] | None:
    """``"1.5,2"`` → [1.5, 2.0] (one value or one per joint); None stays None."""
    if text is None:
        return None
    try:
        values = [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ParameterError(f"{option} {text!r}: expected numbers separated by commas, "
                             "e.g. 2.5 or 2,3.5") from None
    if not values:
        raise ParameterError(f"{option} {text!r}: expected at least one number")
    return values


def parse_names(text: str | None, option: str) -> tuple[str, ...] | None:
    """``"a,b"`` → ("a", "b"); None stays None; an empty list is an error."""
    if text is None:
        return None
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        raise ParameterError(f"{option} {text!r}: expected names separated by commas")
    return names


def not_stdout(path: str | Path, option: str = "--out") -> None:
    """``-`` (stdout, by the shell's convention) cannot take a folder of files: an error pointing to
    ``--json``."""
    if str(path).strip() == "-":
        raise ParameterError(f"{option} -: the outputs are several files and need a folder; give a folder "
                             "name (for the result on stdout use --json)")


def output_dir(path: str | Path) -> Path:
    """The output folder, created if missing; an existing file of that name (or ``-``) is an error."""
    not_stdout(path)
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out}: exists and is not a folder; choose another path")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--out {out}: cannot create the folder ({exc.strerror})") from None
    return out


def output_file(path: str | Path | None, option: str) -> Path | None:
    """An output file named by ``option``, checked before the work starts: not a folder, its folder
    created if missing and writable (None passes through)."""
    if path is None:
        return None
    out = Path(path)
    if out.is_dir():
        raise ParameterError(f"{option} {out}: is a folder; give a file name")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{option} {out}: cannot create its folder ({exc.strerror})") from None
    if not os.access(out.parent, os.W_OK):
        raise ParameterError(f"{option} {out}: folder {out.parent} is not writable")
    return out


def positive(value: float | None, option: str, unit: str = "s") -> None:
    """``option`` must be > 0 (None passes)."""
    if value is not None and not value > 0:
        raise ParameterError(f"{option} must be > 0 {unit}, got {value}")


def existing_files(paths: Sequence[str], what: str = "log") -> list[Path]:
    """The given paths as files (or rosbag2 bag folders); a missing one is an error naming it."""
    from ..logs.rosbag2 import is_bag

    out: list[Path] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            if is_bag(path):
                out.append(path)
                continue
            raise ParameterError(f"{what} {p}: is a folder, not a file (nor a rosbag2 bag: no metadata.yaml)")
        if not path.is_file():
            raise ParameterError(f"{what} {p}: no such file")
        out.append(path)
    return out


def format_table(rows: Sequence[Sequence[str]], groups: Sequence[tuple[str, int]] | None = None,
                 indent: str = "  ") -> list[str]:
    """Lines of a text table: ``rows[0]`` is the header (underlined); ``groups`` (title, columns spanned)
    adds a line of group titles above it."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out: list[str] = []
    if groups:
        cells, col = [], 0
        for title, span in groups:
            width = sum(widths[col:col + span]) + 2 * (span - 1)
            cells.append(title.center(width) if title else " " * width)
            col += span
        out.append(indent + "  ".join(cells).rstrip())
    for k, r in enumerate(rows):
        out.append(indent + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if k == 0:
            out.append(indent + "  ".join("-" * w for w in widths))
    return out


def add_log_arguments(parser: argparse.ArgumentParser) -> None:
    """``--topic`` and ``--joint-map``: how a log's joint states are found."""
    parser.add_argument("--topic", help="MCAP topic with the joint states (default: the one JointState "
                                        "topic, or /joint_states)")
    parser.add_argument("--joint-map", metavar="FILE",
                        help="joint map (TOML): for CAN logs which frame/signal gives q, q̇, τ per joint; "
                             "for tables with other headers its [table] section names the columns")
    parser.add_argument("--dbc", metavar="FILE",
                        help="CAN logs: the DBC that decodes the frames (default: the joint map's, else the "
                             "packaged arm.dbc)")
    parser.add_argument("--allow-truncated", action="store_true",
                        help="read a cut-off MCAP up to its last complete record (counted as a warning)")
    parser.add_argument("--clock", choices=("auto", "stamp", "log"), default="auto",
                        help="ROS 2 records: time from header.stamp or the log time (default auto: stamps, "
                             "a zero/backwards prefix dropped, the log time when stamps are unusable)")
    parser.add_argument("--max-gap", type=float, metavar="S",
                        help="a longer interval between samples re-initialises observers and detectors "
                             "(default: 5 median sample periods)")


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """``--robot`` / ``--urdf``: the robot model."""
    group = parser.add_mutually_exclusive_group()
    from ..robots.select import DEFAULT_ROBOT, PRESETS, URDF_PRESETS

    names = ", ".join([*sorted(PRESETS), *URDF_PRESETS])
    group.add_argument("--robot", metavar="NAME",
                       help=f"robot preset: {names} (default: the URDF a ROS 2 bag carries on "
                            f"/robot_description, else {DEFAULT_ROBOT}, the paper's 2-link arm)")
    group.add_argument("--urdf", metavar="FILE", help="robot model from a URDF file (needs the urdf extra)")
    parser.add_argument("--joints", metavar="LIST",
                        help="comma-separated log joints the robot models, in the robot's order "
                             "(default: all joints of the log)")
    parser.add_argument("--robot-params", metavar="FILE",
                        help="robot parameter file (TOML: friction, motor data; URDF robots only)")


def add_result_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--json`` (``what`` as one JSON object on stdout instead of text) and ``-q/--quiet`` (print nothing
    but errors and warnings), mutually exclusive; :func:`emit` honours them."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("--json", action="store_true", help=f"print {what} as one JSON object on stdout")
    group.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors and warnings")


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no NaN), Paths as strings."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def emit(args: argparse.Namespace, text: str, data: Any) -> None:
    """Print the subcommand's result: ``data`` as one JSON line with ``--json``, nothing with ``--quiet``,
    else ``text``."""
    if getattr(args, "json", False):
        print(json.dumps(_finite(data), allow_nan=False, ensure_ascii=False))
    elif not getattr(args, "quiet", False):
        print(text, end="" if text.endswith("\n") else "\n")
