"""Log readers and writers by format; :func:`open_log` picks the reader through the format registry
(:mod:`fto_fmi.logs.registry`: name → reader, describer).

Every reader returns :class:`~fto_fmi.samples.JointSamples` with ``meta["read_report"]`` (a
:class:`ReadReport` of what was skipped, dropped or derived) and ``meta["format"]``. The rules shared by all
formats (non-finite values, duplicate and decreasing time, missing velocity) are in
:mod:`fto_fmi.logs.assemble`, gaps in :mod:`fto_fmi.logs.gaps`; the formats and their columns/topics are
described in ``logs/README.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import LogError
from ..samples import JointSamples
from .assemble import T0_KEY, apply_joint_map
from .gaps import mark_gaps
from .mcap_io import GROUND_TRUTH_TOPIC, JOINT_STATES_TOPIC, McapWriter, read_mcap, seconds_to_ns
from .registry import LOG_FORMATS, ReadOptions, check_not_lfs_pointer, check_options, format_for
from .report import ReadReport
from .table import read_csv, read_parquet, write_table

if TYPE_CHECKING:
    from .joint_map import JointMap

#: Suffix → format description, as :func:`open_log` reads them (``.gz`` is allowed after a CAN log suffix).
FORMATS: dict[str, str] = {s: f.description for f in LOG_FORMATS.values() for s in f.suffixes if s != "/"}


def __getattr__(name: str) -> Any:
    """The CAN log reader and writer and the joint map, imported on first use (python-can and cantools
    take ~0.5 s to import, and reading an MCAP or a table without a joint map needs neither)."""
    if name in ("read_can_log", "write_can_log"):
        from . import canlog

        return getattr(canlog, name)
    if name == "JointMap":
        from .joint_map import JointMap

        return JointMap
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def log_format(path: str | Path) -> str:
    """The registry name of a path's format (``mcap``, ``rosbag2``, ``can``, ``table``); else LogError."""
    return format_for(path).name


def open_log(path: str | Path, *, topic: str | None = None, joint_map: JointMap | str | Path | None = None,
             dbc: Any = None, ground_truth_topic: str = GROUND_TRUTH_TOPIC, allow_truncated: bool = False,
             cutoff_hz: float | None = None, joints: Sequence[str] | None = None, clock: str | None = None,
             max_gap: float | None = None, **can_options: float) -> JointSamples:
    """Read a joint-state log of any supported format (:data:`LOG_FORMATS`) into samples.

    - ``topic`` / ``ground_truth_topic`` / ``allow_truncated`` / ``clock`` (``auto``, ``stamp``, ``log``):
      ROS 2 records (MCAP, rosbag2);
    - ``joints``: the joints to read, by name (ROS 2 records select them per message; other formats keep
      those columns); default: all the record has;
    - ``joint_map`` (a :class:`JointMap` or TOML path) and ``dbc`` (path or cantools database): required
      meaning for CAN logs (default: the simulated arm's); for MCAP and tables the map, if given, converts
      position/velocity/effort by joint name (e.g. effort recorded as motor current);
    - ``cutoff_hz``: optional low-pass (Hz) of a velocity derived from position when the log has none;
    - ``max_gap``: s; a longer interval between samples re-initialises the observers there
      (:mod:`fto_fmi.logs.gaps`; default 5 median sample periods; CAN logs: the sample former's ``gap``,
      the live listener's rule, unless ``max_gap`` is given);
    - ``can_options``: ``gap``, ``jump``, ``period`` of the sample former (:mod:`fto_fmi.can.assembler`).
    """
    path = Path(path)
    if not path.exists():
        raise LogError(f"{path}: file not found")
    check_not_lfs_pointer(path)
    fmt = format_for(path)
    given = [name for name, value in (("topic", topic), ("dbc", dbc), ("clock", clock),
                                      ("can_options", can_options or None)) if value is not None]
    check_options(fmt, path, given)
    options = ReadOptions(topic=topic, ground_truth_topic=ground_truth_topic, allow_truncated=allow_truncated,
                          joints=None if joints is None else tuple(joints), clock=clock or "auto",
                          joint_map=joint_map, dbc=dbc, cutoff_hz=cutoff_hz, can_options=dict(can_options))
    samples = fmt.reader(path, options)
    if joint_map is not None and fmt.name != "can" and _converts(joint_map):
        from .joint_map import JointMap

        jm = joint_map if isinstance(joint_map, JointMap) else JointMap.load(joint_map)
        samples = apply_joint_map(samples, jm)
    if joints is not None and "clock" not in fmt.options:
        samples = samples.reorder(joints)
    if fmt.name == "can" and max_gap is None:
        return samples  # the cycle assembler already resets at its gap, as the live listener does
    return mark_gaps(samples, max_gap)


def _converts(joint_map: JointMap | str | Path) -> bool:
    """Whether a joint map converts values by joint name ([[joint]] entries); a file with only a
    ``[table]`` column map does not."""
    from .joint_map import JointMap

    if isinstance(joint_map, JointMap):
        return True
    import tomllib

    try:
        return "joint" in tomllib.loads(Path(joint_map).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return True  # JointMap.load says what is wrong with it


__all__ = [
    "FORMATS", "GROUND_TRUTH_TOPIC", "JOINT_STATES_TOPIC", "LOG_FORMATS", "T0_KEY", "JointMap", "McapWriter",
    "ReadReport", "apply_joint_map", "log_format", "open_log", "read_can_log", "read_csv", "read_mcap",
    "read_parquet", "seconds_to_ns", "write_can_log", "write_table",
]
