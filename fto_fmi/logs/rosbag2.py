"""rosbag2 records: bag folders (``metadata.yaml`` + storage files), ``.db3`` files, file-compressed files.

What ``ros2 bag record`` writes, read as one record:

- a **folder** with ``metadata.yaml``: its ``storage_identifier`` (``mcap`` or ``sqlite3``) and
  ``relative_file_paths`` in order — a split bag (``_0``, ``_1`` …) is one record, its parts' messages
  back to back; a folder without ``metadata.yaml`` (a recorder killed before writing it) is read from its
  storage files in the order of their ``_N`` suffix, with a warning;
- **file compression** (``--compression-mode file``: ``.mcap.zstd``, ``.db3.zstd``): each file is
  decompressed as a stream into a temporary file, read, and removed;
- **message compression** (``--compression-mode message``): each payload is a zstd frame, decompressed
  before decoding (:func:`fto_fmi.logs.joint_states.decompress_messages`, for any storage);
- **sqlite3 storage** (``.db3``, the default of ROS 2 Humble): the documented tables (``topics``,
  ``messages``, optional ``message_definitions``) read with the standard library's ``sqlite3``, batches
  of :data:`DB3_BATCH` ids decoded by the same NumPy path as MCAP, the record put in timestamp order as
  rosbag2 reads it (the ``topics`` table gives the type by name; its definition, when stored, is used).

Each part yields the MCAP reader's items (``Schema``, ``Channel``, ``MessageBatch``), so the rules of
:mod:`fto_fmi.logs.joint_states` (topics, joints by name, clocks) are the same for every layout.
"""

from __future__ import annotations

import re
import shutil
import sqlite3
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Schema

from ..errors import LogError
from ..samples import JointSamples
from .joint_states import GROUND_TRUTH_TOPIC, Part, read_joint_states
from .mcap_scan import READ_THREADS, McapScanner, MessageBatch
from .read_threads import read_threads
from .report import ReadReport

#: Message ids per batch read from a .db3 (bounds memory; one NumPy decode per batch and shape).
DB3_BATCH = 1 << 15
_PART_NUMBER = re.compile(r"_(\d+)\.(?:mcap|db3)(?:\.zstd)?$")
_PAD = b"\0" * 31   # where an MCAP message record's header would be: batches index payloads after it


@dataclass
class BagLayout:
    """What a rosbag2 path holds: storage, files in order, compression, and the metadata (if any)."""

    path: Path
    storage: str
    files: list[Path]
    compression_mode: str = ""
    compression_format: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def is_bag(path: Path) -> bool:
    """A rosbag2 folder (``metadata.yaml`` or storage files in it), a ``.db3``, or a file-compressed
    storage file (``.mcap.zstd``, ``.db3.zstd``)."""
    name = path.name.lower()
    if path.is_dir():
        return (path / "metadata.yaml").is_file() or any(_storage_files(path))
    return name.endswith(".db3") or name.endswith(".mcap.zstd") or name.endswith(".db3.zstd")


def _storage_files(folder: Path) -> list[Path]:
    """Storage files named as rosbag2 names them (``<bag>_<N>.mcap``, ``.db3``, ``+ .zstd``)."""
    files = [p for p in folder.iterdir() if p.is_file() and _PART_NUMBER.search(p.name.lower())]

    def number(p: Path) -> tuple[int, str]:
        m = _PART_NUMBER.search(p.name.lower())
        return (int(m.group(1)) if m else -1, p.name)
    return sorted(files, key=number)


def _yaml(path: Path) -> dict[str, Any]:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        data = YAML(typ="safe").load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, YAMLError) as exc:
        raise LogError(f"{path}: not a readable metadata.yaml ({type(exc).__name__}: {exc})") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise LogError(f"{path}: no rosbag2_bagfile_information; not a rosbag2 metadata.yaml")
    return info


def _storage_of(path: Path) -> str:
    name = path.name.lower().removesuffix(".zstd")
    return "sqlite3" if name.endswith(".db3") else "mcap"


def bag_layout(path: str | Path) -> BagLayout:
    """The layout of a rosbag2 folder or file (see the module docstring); LogError if unusable."""
    path = Path(path)
    if not path.is_dir():
        mode = "file" if path.name.lower().endswith(".zstd") else ""
        return BagLayout(path, _storage_of(path), [path], mode, "zstd" if mode else "")
    meta_path = path / "metadata.yaml"
    if meta_path.is_file():
        info = _yaml(meta_path)
        storage = str(info.get("storage_identifier") or "")
        rel = info.get("relative_file_paths") or [f.get("path") for f in info.get("files") or []
                                                  if isinstance(f, dict)]
        if not isinstance(rel, list) or not rel:
            raise LogError(f"{meta_path}: lists no storage files (relative_file_paths)")
        files = [path / str(r) for r in rel]
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise LogError(f"{path}: files {missing} listed in metadata.yaml are missing")
        if storage not in ("mcap", "sqlite3"):
            storage = _storage_of(files[0])
        mode = str(info.get("compression_mode") or "").lower()
        fmt = str(info.get("compression_format") or "").lower()
        if mode and fmt not in ("", "zstd"):
            raise LogError(f"{meta_path}: compression format {fmt!r} is not supported (zstd is)")
        return BagLayout(path, storage, files, mode, fmt, info)
    files = _storage_files(path)
    if not files:
        raise LogError(f"{path}: is a folder without metadata.yaml or .mcap/.db3 files; give a log file or a "
                       "rosbag2 folder")
    kinds = {_storage_of(f) for f in files}
    if len(kinds) > 1:
        raise LogError(f"{path}: holds both .mcap and .db3 files and no metadata.yaml; give one file")
    mode = "file" if all(f.name.lower().endswith(".zstd") for f in files) else ""
    return BagLayout(path, kinds.pop(), files, mode, "zstd" if mode else "",
                     warnings=[f"no metadata.yaml (a recording not closed?); read {', '.join(f.name for f in files)}"
                               " in the order of their numbers"])


def _decompressed(path: Path, folder: Path) -> Path:
    """``path`` (zstd) decompressed as a stream into ``folder``."""
    import zstandard

    target = folder / path.name.removesuffix(".zstd").removesuffix(".ZSTD")
    try:
        with open(path, "rb") as src, open(target, "wb") as dst:
            zstandard.ZstdDecompressor().copy_stream(src, dst)
    except zstandard.ZstdError as exc:
        raise LogError(f"{path}: does not decompress (zstd: {exc}); the file is damaged") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot decompress ({exc.strerror or exc})") from None
    return target


# ---------------------------------------------------------------------------------------------- sqlite3
def _connect(path: Path) -> sqlite3.Connection:
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        db.execute("SELECT count(*) FROM sqlite_master").fetchone()
    except sqlite3.Error as exc:
        raise LogError(f"{path}: not a readable rosbag2 sqlite3 file ({exc})") from None
    return db


def _db3_tables(db: sqlite3.Connection, path: Path) -> set[str]:
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if not {"topics", "messages"} <= tables:
        raise LogError(f"{path}: an sqlite3 file without rosbag2's topics/messages tables; not a bag")
    return tables


def db3_topics(db: sqlite3.Connection, path: Path) -> list[dict[str, Any]]:
    """The ``topics`` table (id, name, type, serialization_format, offered_qos_profiles) and the stored
    message definitions (``message_definitions``, newer rosbag2) as dicts."""
    tables = _db3_tables(db, path)
    cols = [r[1] for r in db.execute("PRAGMA table_info(topics)")]
    want = [c for c in ("id", "name", "type", "serialization_format", "offered_qos_profiles") if c in cols]
    rows = [dict(zip(want, r, strict=True)) for r in db.execute(f"SELECT {', '.join(want)} FROM topics")]
    defs: dict[str, tuple[str, str]] = {}
    if "message_definitions" in tables:
        for topic_type, encoding, text in db.execute(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"):
            defs[str(topic_type)] = (str(encoding), str(text or ""))
    for row in rows:
        row["definition"] = defs.get(str(row.get("type")))
    return rows


def scan_db3(path: Path, report: ReadReport, wanted: set[int] | None = None
             ) -> Iterator[Schema | Channel | MessageBatch]:
    """A .db3's topics as Schema/Channel items, then the messages of the ``wanted`` topic ids (filled by
    the consumer as it meets the channels; None: all) as batches (:func:`_db3_messages`)."""
    with closing(_connect(path)) as db:
        try:
            topic_ids = []
            for row in db3_topics(db, path):
                enc, text = row["definition"] or ("", "")
                encoding = {"ros2msg": "ros2msg", "ros2idl": "ros2idl"}.get(enc, "")
                tid = int(row["id"])
                topic_ids.append(tid)
                yield Schema(id=tid, name=str(row["type"]), encoding=encoding if text else "",
                             data=text.encode() if encoding else b"")
                yield Channel(id=tid, topic=str(row["name"]), message_encoding=str(row["serialization_format"]),
                              schema_id=tid,
                              metadata={"offered_qos_profiles": str(row.get("offered_qos_profiles") or "")})
            chosen = sorted(topic_ids if wanted is None else wanted & set(topic_ids))
            if chosen:
                yield from _db3_messages(db, chosen)
        except sqlite3.Error as exc:
            raise LogError(f"{path}: not a readable rosbag2 sqlite3 file ({exc})") from None
    report.info["storage"] = "sqlite3"


def _db3_messages(db: sqlite3.Connection, topics: list[int]) -> Iterator[MessageBatch]:
    """The wanted topics' messages in storage (id) order, per range of :data:`DB3_BATCH` ids: one query
    gives their topic ids, timestamps, lengths and data as one blob (``group_concat``: a few Python
    objects per batch, not per message). The reader puts them in timestamp order afterwards, as rosbag2
    reads a ``.db3`` (``ORDER BY timestamp``)."""
    where = f"topic_id IN ({', '.join(str(int(t)) for t in topics)})"
    lo, hi = db.execute(f"SELECT min(id), max(id) FROM messages WHERE {where}").fetchone()
    if lo is None:
        return
    one = len(topics) == 1  # then the topic id column need not be fetched
    chan_column = "count(*)" if one else "group_concat(topic_id)"

    def ints(text: str) -> np.ndarray:
        return np.fromstring(text, dtype=np.int64, sep=",")  # text mode (not deprecated)
    for first in range(int(lo), int(hi) + 1, DB3_BATCH):
        chans, times, lengths, blob = db.execute(
            f"SELECT {chan_column}, group_concat(timestamp), group_concat(length(data)), "
            f"CAST(group_concat(data, x'') AS BLOB) FROM messages WHERE {where} AND id BETWEEN ? AND ?",
            (first, first + DB3_BATCH - 1)).fetchone()
        if times is None:
            continue
        sizes = ints(lengths)
        if len(blob or b"") != int(sizes.sum()):
            raise sqlite3.DatabaseError("message data and lengths disagree")
        ids = np.full(sizes.size, topics[0], dtype=np.int64) if one else ints(chans)
        yield _packed_batch(bytes(blob or b""), ids, ints(times), sizes)


def _packed_batch(blob: bytes, chans: np.ndarray, times: np.ndarray, sizes: np.ndarray) -> MessageBatch:
    """Payloads back to back in ``blob`` → a batch over the blob itself (no copy): a batch locates payload
    i at ``offsets[i] + 31`` (after an MCAP record header), so ``offsets`` are the payload starts − 31."""
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    return MessageBatch(np.frombuffer(blob, dtype=np.uint8), starts - 31, chans.astype(np.uint16),
                        times.astype(np.int64), sizes.astype(np.int64), 0)


# ---------------------------------------------------------------------------------------------- reading
def _part_items(file: Path, layout: BagLayout, report: ReadReport, allow_truncated: bool,
                wanted: set[int]) -> Iterator[Schema | Channel | MessageBatch | object]:
    tmp: str | None = None
    try:
        if file.name.lower().endswith(".zstd"):
            tmp = tempfile.mkdtemp(prefix=".fto-bag-")
            file = _decompressed(file, Path(tmp))
        if _storage_of(file) == "sqlite3":
            yield from scan_db3(file, report, wanted)
        else:
            yield from McapScanner(file, report, allow_truncated=allow_truncated, reuse_buffer=True,
                                   threads=read_threads(READ_THREADS))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def read_bag(path: str | Path, *, topic: str | None = None, ground_truth_topic: str = GROUND_TRUTH_TOPIC,
             allow_truncated: bool = False, cutoff_hz: float | None = None, joints: Sequence[str] | None = None,
             clock: str = "auto", report: ReadReport | None = None) -> JointSamples:
    """Joint samples from a rosbag2 folder, ``.db3`` or file-compressed storage file (one record)."""
    path = Path(path)
    report = report or ReadReport(str(path))
    layout = bag_layout(path)
    for w in layout.warnings:
        report.warn(w)
    parts: list[Part] = [(str(f), partial(_part_items, f, layout, report, allow_truncated)) for f in layout.files]
    meta = {"bag": {"storage": layout.storage, "files": [f.name for f in layout.files],
                    "compression": layout.compression_mode or None}}
    return read_joint_states(path, parts, topic=topic, ground_truth_topic=ground_truth_topic, joints=joints,
                             clock=clock, cutoff_hz=cutoff_hz, report=report, fmt="rosbag2", meta=meta,
                             log_time_order=layout.storage == "sqlite3")
