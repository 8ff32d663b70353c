"""The log formats, by name: how each is recognised, read and described (python-can ``MESSAGE_READERS``
style: one table instead of if-chains).

:data:`LOG_FORMATS` maps a format name to a :class:`LogFormat` (suffixes, reader, describer, the read
options that apply to it); :func:`format_for` picks the entry for a path (a folder → ``rosbag2``; a
``.csv`` is sniffed, python-can's CSV being a CAN log). Readers and describers are imported on use, so
asking for a table does not load python-can or rosbags. Every reader gets the same :class:`ReadOptions`;
an option given for a format it does not apply to is an error naming both.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import LogError
from ..samples import JointSamples
from .joint_states import GROUND_TRUTH_TOPIC


@dataclass(frozen=True)
class ReadOptions:
    """What a reader may be told (each format uses the ones in its :attr:`LogFormat.options`).

    ``topic``, ``ground_truth_topic``, ``allow_truncated``, ``joints`` (per-message selection by name),
    ``clock`` (``auto``/``stamp``/``log``): ROS 2 records; ``joint_map`` (a JointMap or TOML path) and
    ``dbc``: CAN logs (the map also converts MCAP/table values by joint name); ``cutoff_hz``: low-pass (Hz)
    of a derived velocity; ``can_options``: the cycle assembler's ``gap``, ``jump``, ``span_fraction``.
    """

    topic: str | None = None
    ground_truth_topic: str = GROUND_TRUTH_TOPIC
    allow_truncated: bool = False
    joints: tuple[str, ...] | None = None
    clock: str = "auto"
    joint_map: Any = None
    dbc: Any = None
    cutoff_hz: float | None = None
    can_options: dict[str, float] = field(default_factory=dict)


Reader = Callable[[Path, ReadOptions], JointSamples]
Describer = Callable[[Path, ReadOptions], dict[str, Any]]


@dataclass(frozen=True)
class LogFormat:
    """One log format: its name, what it is, its suffixes, its reader and describer."""

    name: str
    description: str
    suffixes: tuple[str, ...]
    reader: Reader
    describer: Describer
    #: ReadOptions fields that mean something for this format (beyond joint_map, cutoff_hz, joints)
    options: frozenset[str] = frozenset()


# ------------------------------------------------------------------ readers (imported on use)
def _read_mcap(path: Path, o: ReadOptions) -> JointSamples:
    from .mcap_io import read_mcap

    return read_mcap(path, topic=o.topic, ground_truth_topic=o.ground_truth_topic, allow_truncated=o.allow_truncated,
                     cutoff_hz=o.cutoff_hz, joints=o.joints, clock=o.clock)


def _read_bag(path: Path, o: ReadOptions) -> JointSamples:
    from .rosbag2 import read_bag

    return read_bag(path, topic=o.topic, ground_truth_topic=o.ground_truth_topic, allow_truncated=o.allow_truncated,
                    cutoff_hz=o.cutoff_hz, joints=o.joints, clock=o.clock)


def _read_can(path: Path, o: ReadOptions) -> JointSamples:
    from .canlog import read_can_log

    return read_can_log(path, joint_map=o.joint_map, dbc=o.dbc, cutoff_hz=o.cutoff_hz, assembler=o.can_options)


def _read_table(path: Path, o: ReadOptions) -> JointSamples:
    from .table import read_csv, read_parquet
    from .table_map import TableMap

    columns = TableMap.load(o.joint_map) if isinstance(o.joint_map, str | Path) else None
    if path.suffix.lower() == ".csv":
        return read_csv(path, cutoff_hz=o.cutoff_hz, columns=columns)
    return read_parquet(path, cutoff_hz=o.cutoff_hz, columns=columns)


# ------------------------------------------------------------------ describers (imported on use)
def _describe_mcap(path: Path, o: ReadOptions) -> dict[str, Any]:
    from .describe import describe_mcap

    return describe_mcap(path)


def _describe_bag(path: Path, o: ReadOptions) -> dict[str, Any]:
    from .rosbag2_info import describe_bag

    return describe_bag(path)


def describe_can_log(path: Path, o: ReadOptions) -> dict[str, Any]:
    """The CAN describer: the one place the registry calls the CAN description code."""
    from ..can.describe import describe_can_log as describe

    return describe(path, o.joint_map, o.dbc)


def _describe_table(path: Path, o: ReadOptions) -> dict[str, Any]:
    from .describe import describe_table

    return describe_table(path)


_ROS = frozenset({"topic", "ground_truth_topic", "allow_truncated", "clock"})

#: Format name → format, in the order ``info`` and error messages list them.
LOG_FORMATS: dict[str, LogFormat] = {
    "mcap": LogFormat("mcap", "MCAP, ROS 2 sensor_msgs/msg/JointState (CDR, ros2msg or ros2idl schema; or JSON)",
                      (".mcap",), _read_mcap, _describe_mcap, _ROS),
    "rosbag2": LogFormat("rosbag2", "rosbag2 bag: a folder with metadata.yaml (mcap or sqlite3 storage, split, "
                         "compressed), a .db3 file, or a .mcap.zstd/.db3.zstd file",
                         (".db3", ".zstd", "/"), _read_bag, _describe_bag, _ROS),
    "can": LogFormat("can", "CAN log (candump .log, Vector .asc/.blf, PEAK .trc, python-can .csv; .gz too), "
                     "decoded with a DBC and a joint map", (".log", ".asc", ".blf", ".trc", ".csv", ".gz"),
                     _read_can, describe_can_log, frozenset({"dbc", "can_options"})),
    "table": LogFormat("table", "CSV or Parquet table (t, q_<joint>, qd_<joint>, tau_<joint>, tau_ext_<joint>)",
                       (".csv", ".parquet", ".pq"), _read_table, _describe_table),
}

#: The pointer file Git LFS leaves in place of a file not pulled.
LFS_POINTER = b"version https://git-lfs.github.com/spec/"


def check_not_lfs_pointer(path: Path) -> None:
    """A Git LFS pointer (a small text file standing for the log) → LogError saying so."""
    if not path.is_file():
        return
    try:
        with open(path, "rb") as fh:
            head = fh.read(200)
    except OSError:
        return
    if head.startswith(LFS_POINTER):
        size = next((line.split()[1].decode(errors="replace") for line in head.splitlines()
                     if line.startswith(b"size ") and len(line.split()) > 1), "?")
        raise LogError(f"{path}: is a Git LFS pointer (for a {size}-byte file), not the log itself; run "
                       "`git lfs pull` to fetch it")


def format_for(path: str | Path) -> LogFormat:
    """The format of ``path``: a folder or ``.db3``/``.zstd`` → rosbag2; else by suffix (a ``.csv`` is
    sniffed, ``.gz`` only after a CAN log suffix); else LogError listing the known ones."""
    p = Path(path)
    last = p.suffix.lower()
    if last == ".mcap" and not p.is_dir():  # the common cases first: without importing the CAN stack
        return LOG_FORMATS["mcap"]
    if last in (".parquet", ".pq") and not p.is_dir():
        return LOG_FORMATS["table"]
    from .canlog import base_suffix, is_can_csv

    if p.is_dir():
        from .rosbag2 import is_bag

        if is_bag(p):
            return LOG_FORMATS["rosbag2"]
        raise LogError(f"{p}: is a folder without metadata.yaml or .mcap/.db3 files; give a log file or a "
                       "rosbag2 folder")
    name = p.name.lower()
    if name.endswith((".db3", ".mcap.zstd", ".db3.zstd")):
        return LOG_FORMATS["rosbag2"]
    suffix = base_suffix(p)
    gz = p.suffix.lower() == ".gz"
    if suffix == ".mcap" and not gz:
        return LOG_FORMATS["mcap"]
    if suffix in (".parquet", ".pq") and not gz:
        return LOG_FORMATS["table"]
    if suffix == ".csv" and not gz:
        return LOG_FORMATS["can" if is_can_csv(p) else "table"]
    if suffix in (".log", ".asc", ".blf", ".trc", ".csv"):
        return LOG_FORMATS["can"]
    known = sorted({s for f in LOG_FORMATS.values() for s in f.suffixes if s != "/"})
    raise LogError(f"{p}: unknown log format {suffix or '(no suffix)'!r}; known: {', '.join(known)} and "
                   "rosbag2 folders")


def check_options(fmt: LogFormat, path: Path, given: Sequence[str]) -> None:
    """An option given (``topic``, ``dbc``, ``clock``, ``can_options``) that the format does not use →
    LogError naming it."""
    flags = {"topic": "topic= (--topic)", "dbc": "dbc= (--dbc)", "clock": "clock= (--clock)",
             "can_options": "the sample former's gap/jump/period (--rate)"}
    for name in given:
        if name not in fmt.options:
            shown = {"mcap": "MCAP", "can": "CAN"}
            users = [shown.get(f.name, f.name) for f in LOG_FORMATS.values() if name in f.options]
            raise LogError(f"{path}: {flags.get(name, name)} applies to {' and '.join(users)} logs only")
