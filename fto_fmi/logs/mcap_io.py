"""MCAP (ROS 2) joint-state logs: :func:`read_mcap` → :class:`JointSamples`, and :class:`McapWriter`.

Reading (one pass, chunk by chunk, memory bounded by the chunk size):

- the joint-state topic is ``topic``, else ``/joint_states`` if present, else the one JointState topic
  (topics under ``/fto/`` — estimates written by ``analyze`` — and the ground-truth topic don't count);
- ``sensor_msgs/msg/JointState`` in CDR is decoded in NumPy batches (:mod:`fto_fmi.logs.cdr`); other ROS 2
  message types with ``header``, ``name``, ``position``, ``effort`` (and optionally ``velocity``) fields
  go through mcap-ros2-support's decoder; JSON channels with the same fields are read too;
- joint order from ``name[]`` of the first message; any later change is a :class:`LogError` naming the
  message; time from ``header.stamp`` (or the log time if every stamp is zero), in seconds since the
  first sample (its absolute time in ns is ``meta["t0_ns"]``);
- ground truth: JointState on ``/ground_truth/tau_ext`` (effort = τ_d, N·m) → ``tau_ext_ref``;
- ``/robot_description`` (std_msgs/msg/String) → ``meta["robot_description"]``; metadata records →
  ``meta["mcap_metadata"]``.

Writing: :class:`McapWriter` builds chunks itself (whole batches of messages as one NumPy array, not one
Python call per message), indexes them like the reference writer (message indexes, chunk indexes,
statistics, summary offsets) and appears under its final name only when closed without error.
Times at this boundary are integer nanoseconds; :func:`seconds_to_ns` converts.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from ..errors import LogError, ParameterError
from ..samples import JointSamples
from . import cdr
from .assemble import T0_KEY, finish_samples, relative_seconds
from .mcap_scan import MAGIC, McapScanner, MessageBatch, RawChunk
from .report import ReadReport

JOINT_STATES_TOPIC = "/joint_states"
GROUND_TRUTH_TOPIC = "/ground_truth/tau_ext"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
ESTIMATE_PREFIX = "/fto/"
LIBRARY = "fto-fmi"


def seconds_to_ns(t: np.ndarray | float, t0_ns: int = 0) -> np.ndarray:
    """Times in s (relative) → int64 ns at the MCAP boundary: ``t0_ns + round(t · 10⁹)``."""
    return t0_ns + np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


# ============================================================================================== writer
_MSG_FIXED = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log_time, publish_time


class McapWriter:
    """An MCAP file written incrementally and atomically (temp file + rename on :meth:`close`).

    Use as a context manager: on an exception inside the ``with`` block the temporary file is removed and
    nothing appears at ``path``. Messages go into zstd (or lz4 / uncompressed) chunks of about
    ``chunk_size`` bytes, written as they fill, so memory stays bounded on long recordings.
    """

    def __init__(self, path: str | Path, *, compression: str = "zstd", chunk_size: int = 1 << 20,
                 profile: str = "ros2") -> None:
        if compression not in ("zstd", "lz4", ""):
            raise ParameterError(f"mcap writer: compression must be 'zstd', 'lz4' or '', got {compression!r}")
        if chunk_size < 1024:
            raise ParameterError(f"mcap writer: chunk_size must be >= 1024 bytes, got {chunk_size}")
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            self._fh = open(self._tmp, "wb")  # noqa: SIM115 - closed in close()/abort()
        except OSError as exc:
            raise LogError(f"{self.path}: cannot write ({exc.strerror}); check the directory") from None
        self._closed = False
        self._schemas: dict[tuple[str, str, bytes], Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._channel_keys: dict[tuple[str, str, int], int] = {}
        self._topics: dict[str, int] = {}
        self._metadata_index: list[MetadataIndex] = []
        self._chunk_index: list[ChunkIndex] = []
        self._counts: dict[int, int] = {}
        self._n_messages = 0
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._reset_chunk()
        self._fh.write(MAGIC)
        self._write_record(Header(profile, LIBRARY))

    # ----------------------------------------------------------------- registration
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Schema id for (name, encoding, data), registering it once."""
        key = (name, encoding, bytes(data))
        if key not in self._schemas:
            schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=bytes(data))
            self._schemas[key] = schema
            self._write_record(schema)
        return self._schemas[key].id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        """Channel id for (topic, encoding, schema), registering it once."""
        key = (topic, message_encoding, schema_id)
        if key not in self._channel_keys:
            channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                              schema_id=schema_id, metadata=dict(metadata or {}))
            self._channels[channel.id] = channel
            self._channel_keys[key] = channel.id
            self._write_record(channel)
        self._topics.setdefault(topic, self._channel_keys[key])
        return self._channel_keys[key]

    def _topic_channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
                       message_encoding: str) -> int:
        sid = self.register_schema(schema_name, schema_encoding, schema_data)
        return self.register_channel(topic, message_encoding, sid)

    # ----------------------------------------------------------------- messages
    def write_message(self, channel_id: int, log_time_ns: int, data: bytes,
                      publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """One message record (raw data, already encoded for the channel)."""
        self._check_open()
        if channel_id not in self._channels:
            raise ParameterError(f"mcap writer: unknown channel id {channel_id}")
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        rec = _MSG_FIXED.pack(0x05, 22 + len(data), channel_id, sequence, int(log_time_ns), int(pub)) + data
        self._add(np.frombuffer(rec, dtype=np.uint8), np.zeros(1, dtype=np.int64),
                  np.array([channel_id], dtype=np.uint16), np.array([int(log_time_ns)], dtype=np.int64))

    def write_rows(self, channel_id: int, log_times_ns: np.ndarray, rows: np.ndarray) -> None:
        """B messages of equal size on one channel: ``rows`` [B, size] uint8, ``log_times_ns`` [B]."""
        self._check_open()
        times = np.asarray(log_times_ns, dtype=np.int64)
        b, size = rows.shape
        if times.shape != (b,):
            raise ParameterError(f"mcap writer: {times.shape[0]} times for {b} messages")
        if b == 0:
            return
        rec = np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"), ("log", "<u8"),
                        ("pub", "<u8"), ("data", "u1", (size,))])
        arr = np.empty(b, dtype=rec)
        arr["op"], arr["len"], arr["ch"], arr["seq"] = 0x05, 22 + size, channel_id, 0
        arr["log"] = times
        arr["pub"] = times
        arr["data"] = rows
        starts = np.arange(b, dtype=np.int64) * rec.itemsize
        self._add(arr.view(np.uint8).reshape(-1), starts, np.full(b, channel_id, dtype=np.uint16), times)

    def write_joint_states(self, topic: str, t_ns: np.ndarray, names: Sequence[str], position: np.ndarray,
                           velocity: np.ndarray | None = None, effort: np.ndarray | None = None,
                           frame_id: str = "") -> None:
        """``sensor_msgs/msg/JointState`` (CDR) messages, one per row: stamp = log time = ``t_ns`` [B] ns;
        position [B, n] rad, velocity [B, n] rad/s, effort [B, n] N·m (velocity/effort may be None)."""
        cid = self._topic_channel(topic, cdr.JOINT_STATE, "ros2msg", cdr.JOINT_STATE_MSGDEF.encode(), "cdr")
        t_ns = np.atleast_1d(np.asarray(t_ns, dtype=np.int64))
        if (t_ns < 0).any():
            raise ParameterError(f"mcap writer: {topic}: negative time stamps; pass t0_ns to seconds_to_ns")
        for start in range(0, t_ns.size, 1 << 16):
            sl = slice(start, start + (1 << 16))
            rows = cdr.encode_joint_states(
                t_ns[sl], tuple(names), np.atleast_2d(position)[sl],
                None if velocity is None else np.atleast_2d(velocity)[sl],
                None if effort is None else np.atleast_2d(effort)[sl], frame_id)
            self.write_rows(cid, t_ns[sl], rows)

    def write_samples(self, samples: JointSamples, *, topic: str = JOINT_STATES_TOPIC,
                      ground_truth_topic: str | None = GROUND_TRUTH_TOPIC, t0_ns: int | None = None) -> None:
        """A whole record: JointState on ``topic`` and, if the samples carry a reference, its τ_ext as the
        effort of a JointState on ``ground_truth_topic``. ``t0_ns`` (default ``meta["t0_ns"]`` or 0) is the
        absolute time of t = 0 s."""
        if t0_ns is None:
            t0_ns = int(samples.meta.get(T0_KEY, 0))  # type: ignore[call-overload]
        t_ns = seconds_to_ns(samples.t, t0_ns)
        self.write_joint_states(topic, t_ns, samples.joint_names, samples.q, samples.qd, samples.tau)
        if ground_truth_topic and samples.tau_ext_ref is not None:
            self.write_joint_states(ground_truth_topic, t_ns, samples.joint_names,
                                    np.zeros((len(samples), 0)), None, samples.tau_ext_ref)

    def write_string(self, topic: str, t_ns: int, text: str) -> None:
        """A ``std_msgs/msg/String`` (CDR) message, e.g. the URDF on ``/robot_description``."""
        cid = self._topic_channel(topic, cdr.STRING, "ros2msg", cdr.STRING_MSGDEF.encode(), "cdr")
        self.write_message(cid, t_ns, cdr.encode_string(text))

    def write_json(self, topic: str, t_ns: int, message: Mapping[str, Any], *, schema_name: str,
                   json_schema: Mapping[str, Any] | None = None) -> None:
        """A JSON message (e.g. a collision event) on ``topic``; ``json_schema`` describes it for viewers."""
        data = json.dumps(json_schema or {"type": "object"}, sort_keys=True).encode()
        cid = self._topic_channel(topic, schema_name, "jsonschema", data, "json")
        self.write_message(cid, t_ns, json.dumps(dict(message), allow_nan=False).encode())

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A metadata record (e.g. observer parameters); keys and values are strings."""
        self._check_open()
        record = Metadata(name=name, metadata={str(k): str(v) for k, v in data.items()})
        self._flush_chunk()
        offset = self._fh.tell()
        length = self._write_record(record)
        self._metadata_index.append(MetadataIndex(offset=offset, length=length, name=name))

    def copy_from(self, path: str | Path, *, topics: Iterable[str] | None = None,
                  report: ReadReport | None = None, allow_truncated: bool = False,
                  skip_prefix: str | None = None, skip_metadata: Iterable[str] = ()) -> dict[str, int]:
        """Copy the raw messages (with their schemas and channels) of another MCAP file, optionally only
        ``topics`` and never topics starting with ``skip_prefix``; metadata records are copied too, but
        those named in ``skip_metadata``. Returns topic → messages copied. A cut-off input is
        a :class:`LogError`, or with ``allow_truncated`` copied up to its last complete record (counted
        in ``report``).

        Fast when called first on a fresh writer: chunks whose channel and schema ids come out unchanged
        are copied still compressed, with their message indexes; others are decompressed and re-chunked."""
        wanted = None if topics is None else set(topics)
        skip = set(skip_metadata)
        schemas: dict[int, Schema] = {}
        schema_map: dict[int, int] = {}
        id_map: dict[int, int] = {}
        source_schema: dict[int, int] = {}
        copied: dict[str, int] = {}
        scanner = McapScanner(path, report, raw_chunks=True, allow_truncated=allow_truncated)

        def note(cids: np.ndarray | Iterable[int], counts: Iterable[int]) -> None:
            for cid, count in zip(cids, counts, strict=True):
                topic = self._channels[int(cid)].topic
                copied[topic] = copied.get(topic, 0) + int(count)

        def handle(item: object) -> None:
            if isinstance(item, Schema):
                schemas[item.id] = item
            elif isinstance(item, Channel):
                if wanted is not None and item.topic not in wanted:
                    return
                if skip_prefix is not None and item.topic.startswith(skip_prefix):
                    return
                schema = schemas.get(item.schema_id)
                sid = 0 if schema is None else self.register_schema(schema.name, schema.encoding, schema.data)
                if schema is not None:
                    schema_map[schema.id] = sid
                source_schema[item.id] = item.schema_id
                id_map[item.id] = self.register_channel(item.topic, item.message_encoding, sid, item.metadata)
            elif isinstance(item, Metadata):
                if item.name not in skip:
                    self.add_metadata(item.name, item.metadata)
            elif isinstance(item, RawChunk):
                counts = item.channel_counts()
                verbatim = all(id_map.get(c) == c and schema_map.get(source_schema[c], 0) == source_schema[c]
                               for c in counts)
                if verbatim:
                    self._write_raw_chunk(item, counts)
                    note(counts, counts.values())
                else:
                    for sub in scanner.expand(item):
                        handle(sub)
            elif isinstance(item, MessageBatch):
                keep = np.isin(item.channel_ids, np.fromiter(id_map, dtype=np.uint16, count=len(id_map)))
                if not keep.any():
                    return
                sub = MessageBatch(item.buf, item.offsets[keep], item.channel_ids[keep],
                                   item.log_times[keep], item.sizes[keep], item.file_offset)
                data, starts = sub.records()
                new_ids = np.array([id_map[int(c)] for c in sub.channel_ids], dtype=np.uint16)
                data = data.copy()
                data[starts[:, None] + np.array([9, 10])] = new_ids.astype("<u2").view(np.uint8).reshape(-1, 2)
                self._add(data, starts, new_ids, sub.log_times)
                uniq, cnt = np.unique(new_ids, return_counts=True)
                note(uniq, cnt)

        for item in scanner:
            handle(item)
        return copied

    def _write_raw_chunk(self, raw: RawChunk, counts: Mapping[int, int]) -> None:
        """Write an input chunk and its message indexes unchanged (ids already equal), and index it."""
        self._check_open()
        self._flush_chunk()
        t_lo, t_hi, size, compression, dlen = raw.header()
        start = self._fh.tell()
        self._fh.write(struct.pack("<BQ", 0x06, len(raw.content)) + raw.content)
        chunk_length = self._fh.tell() - start
        index_start = self._fh.tell()
        offsets: dict[int, int] = {}
        for content in raw.indexes:
            (cid,) = struct.unpack_from("<H", content, 0)
            offsets[cid] = self._fh.tell()
            self._fh.write(struct.pack("<BQ", 0x07, len(content)) + content)
        self._chunk_index.append(ChunkIndex(
            message_start_time=t_lo, message_end_time=t_hi, chunk_start_offset=start, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=self._fh.tell() - index_start,
            compression=compression, compressed_size=dlen, uncompressed_size=size))
        for cid, count in counts.items():
            self._counts[cid] = self._counts.get(cid, 0) + count
            self._n_messages += count
        self._t_min = t_lo if self._t_min is None else min(self._t_min, t_lo)
        self._t_max = t_hi if self._t_max is None else max(self._t_max, t_hi)

    # ----------------------------------------------------------------- chunks
    def _reset_chunk(self) -> None:
        self._pieces: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        self._c_min: int | None = None
        self._c_max: int | None = None

    def _add(self, data: np.ndarray, starts: np.ndarray, channel_ids: np.ndarray, times: np.ndarray) -> None:
        """Append whole records (``data`` bytes, record ``starts`` in it) to chunks, splitting as they fill."""
        n = starts.size
        total = data.size
        i = 0
        while i < n:
            room = max(self.chunk_size - self._size, 1)
            # records i..j-1 fit (at least one record per chunk)
            j = int(np.searchsorted(starts, starts[i] + room, side="left"))
            j = min(max(j, i + 1), n)
            lo = int(starts[i])
            hi = total if j == n else int(starts[j])
            self._pieces.append(data[lo:hi].tobytes())
            for cid in np.unique(channel_ids[i:j]):
                sel = np.flatnonzero(channel_ids[i:j] == cid) + i
                self._index.setdefault(int(cid), []).append((times[sel], starts[sel] - lo + self._size))
                self._counts[int(cid)] = self._counts.get(int(cid), 0) + sel.size
            t_lo, t_hi = int(times[i:j].min()), int(times[i:j].max())
            self._c_min = t_lo if self._c_min is None else min(self._c_min, t_lo)
            self._c_max = t_hi if self._c_max is None else max(self._c_max, t_hi)
            self._size += hi - lo
            self._n_messages += j - i
            if self._size >= self.chunk_size:
                self._flush_chunk()
            i = j

    def _flush_chunk(self) -> None:
        if not self._pieces:
            return
        raw = b"".join(self._pieces)
        if self.compression == "zstd":
            import zstandard
            payload = zstandard.ZstdCompressor(level=1).compress(raw)
        elif self.compression == "lz4":
            import lz4.frame
            payload = lz4.frame.compress(raw)
        else:
            payload = raw
        assert self._c_min is not None and self._c_max is not None
        start = self._fh.tell()
        comp = self.compression.encode()
        head = struct.pack("<QQQI", self._c_min, self._c_max, len(raw), zlib.crc32(raw))
        head += struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(payload))
        self._fh.write(struct.pack("<BQ", 0x06, len(head) + len(payload)))
        self._fh.write(head)
        self._fh.write(payload)
        chunk_length = self._fh.tell() - start
        index_start = self._fh.tell()
        offsets: dict[int, int] = {}
        for cid in sorted(self._index):
            parts = self._index[cid]
            t = np.concatenate([p[0] for p in parts])
            o = np.concatenate([p[1] for p in parts])
            order = np.argsort(t, kind="stable")
            pairs = np.empty((t.size, 2), dtype="<u8")
            pairs[:, 0], pairs[:, 1] = t[order], o[order]
            body = struct.pack("<HI", cid, pairs.nbytes) + pairs.tobytes()
            offsets[cid] = self._fh.tell()
            self._fh.write(struct.pack("<BQ", 0x07, len(body)) + body)
        self._chunk_index.append(ChunkIndex(
            message_start_time=self._c_min, message_end_time=self._c_max, chunk_start_offset=start,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=self._fh.tell() - index_start, compression=self.compression,
            compressed_size=len(payload), uncompressed_size=len(raw)))
        self._t_min = self._c_min if self._t_min is None else min(self._t_min, self._c_min)
        self._t_max = self._c_max if self._t_max is None else max(self._t_max, self._c_max)
        self._reset_chunk()

    def flush(self) -> None:
        """Write the chunk in progress now (the file still appears only on :meth:`close`)."""
        self._check_open()
        self._flush_chunk()
        self._fh.flush()

    # ----------------------------------------------------------------- records, finish
    def _write_record(self, record: Any) -> int:
        if record.__class__ not in (Header,):
            self._flush_chunk()  # keep top-level records between chunks, never inside pending data
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._fh.write(data)
        return len(data)

    def _check_open(self) -> None:
        if self._closed:
            raise ParameterError(f"mcap writer: {self.path} is already closed")

    def close(self) -> None:
        """Finish the file (indexes, summary, footer) and move it to its final name."""
        if self._closed:
            return
        try:
            self._flush_chunk()
            self._write_record(DataEnd(0))
            summary_start = self._fh.tell()
            groups: list[tuple[int, list[Any]]] = [
                (0x03, list(self._schemas.values())), (0x04, list(self._channels.values())),
                (0x0B, [Statistics(
                    attachment_count=0, channel_count=len(self._channels),
                    channel_message_counts=dict(self._counts), chunk_count=len(self._chunk_index),
                    message_count=self._n_messages, message_start_time=self._t_min or 0,
                    message_end_time=self._t_max or 0, metadata_count=len(self._metadata_index),
                    schema_count=len(self._schemas))]),
                (0x08, self._chunk_index), (0x0D, self._metadata_index)]
            summary_offsets = []
            for opcode, records in groups:
                if not records:
                    continue
                group_start = self._fh.tell()
                for rec in records:
                    self._write_record(rec)
                summary_offsets.append(SummaryOffset(opcode, group_start, self._fh.tell() - group_start))
            offset_start = self._fh.tell()
            for so in summary_offsets:
                self._write_record(so)
            self._write_record(Footer(summary_start, offset_start, 0))
            self._fh.write(MAGIC)
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self._closed = True

    def abort(self) -> None:
        """Discard the file: nothing appears at ``path``."""
        self._closed = True
        try:
            self._fh.close()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# ============================================================================================== reader
def _schema_fields(schema_text: str) -> set[str]:
    """Top-level field names of a ros2msg schema (before the first dependency block)."""
    fields = set()
    for line in schema_text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("==="):
            break
        parts = line.split()
        if len(parts) >= 2 and "=" not in parts[1]:
            fields.add(parts[1])
    return fields


class _Collector:
    """Accumulates one JointState-like topic: stamps, log times, position, velocity, effort."""

    def __init__(self, path: Path, topic: str, kind: str, schema: Schema | None,
                 truth: bool = False, capacity: int | None = None) -> None:
        self.where = f"{path}: topic {topic}"
        self.topic = topic
        self.truth = truth  #: ground truth: effort only, position may be empty
        self.n_pos = 0
        self.kind = kind
        self.schema_name = schema.name if schema is not None else ""
        self.names: tuple[str, ...] | None = None
        self.n_vel = 0
        self.layout: cdr.Layout | None = None
        self.seen = 0
        #: messages expected (from the file's statistics): arrays of that size are filled in place
        self.capacity = capacity
        self._store: list[np.ndarray] | None = None
        self._filled = 0
        #: per field (stamp, log time, position, velocity, effort): batches beyond the capacity
        self.parts: tuple[list[np.ndarray], ...] = ([], [], [], [], [])
        self._decoder: Any = None
        if kind == "generic":
            from mcap_ros2.decoder import DecoderFactory
            assert schema is not None
            try:
                self._decoder = DecoderFactory().decoder_for("cdr", schema)
            except Exception as exc:  # noqa: BLE001 - mcap_ros2 raises various parse errors
                raise LogError(f"{self.where}: cannot parse schema {schema.name} ({exc})") from None

    # ---------------------------------------------------------------- shape checks
    def _check(self, msg: cdr.JointStateMessage, k: int) -> None:
        n_pos, n_vel, n_eff = msg.position.size, msg.velocity.size, msg.effort.size
        if self.names is None:
            names = msg.names
            n = len(names)
            if n == 0:
                raise LogError(f"{self.where}: message {k} has an empty name[]; joint names are needed")
            if n_pos != n and not (self.truth and n_pos == 0):
                raise LogError(f"{self.where}: message {k} has {n_pos} positions for {n} joint names")
            if n_eff != n:
                raise LogError(f"{self.where}: message {k} has {n_eff} efforts for {n} joint names; the "
                               "observers need the joint torque")
            if n_vel not in (0, n):
                raise LogError(f"{self.where}: message {k} has {n_vel} velocities for {n} joint names")
            self.names, self.n_pos, self.n_vel = names, n_pos, n_vel
            return
        if msg.names != self.names:
            raise LogError(f"{self.where}: joint names change at message {k}: {list(self.names)} -> "
                           f"{list(msg.names)}; crop the log before it or record one arm per topic")
        n = len(self.names)
        if n_pos != self.n_pos or n_eff != n or n_vel != self.n_vel:
            raise LogError(f"{self.where}: message {k} has {n_pos} positions, {n_vel} velocities, {n_eff} "
                           f"efforts, earlier messages {self.n_pos}, {self.n_vel}, {n}; the arrays must not "
                           "change")

    def _from_fields(self, get: Any, k: int) -> cdr.JointStateMessage:
        try:
            stamp_node = get(get(None, "header"), "stamp")
            nanosec = get(stamp_node, "nanosec", True)
            if nanosec is None:  # ROS 1 style JSON
                nanosec = get(stamp_node, "nsec")
            stamp = int(get(stamp_node, "sec")) * 1_000_000_000 + int(nanosec)
            names = tuple(str(x) for x in get(None, "name"))
            values = (get(None, "position"), get(None, "velocity", True), get(None, "effort"))
            arrays = [np.asarray([] if v is None else v, dtype=np.float64).reshape(-1) for v in values]
        except (KeyError, AttributeError, TypeError, ValueError) as exc:
            raise LogError(f"{self.where}: message {k} is not a JointState ({type(exc).__name__}: {exc}); "
                           "choose the joint-state topic") from None
        return cdr.JointStateMessage(stamp, "", names, arrays[0], arrays[1], arrays[2], True)

    def _decode_one(self, data: bytes, k: int) -> cdr.JointStateMessage:
        if self.kind == "fast":
            return cdr.parse_joint_state(data, f"{self.where} message {k}")
        if self.kind == "json":
            try:
                obj = json.loads(data)
            except (ValueError, UnicodeDecodeError) as exc:
                raise LogError(f"{self.where}: message {k} is not valid JSON ({exc})") from None

            def get(node: Any, key: str, optional: bool = False) -> Any:
                node = obj if node is None else node
                return node.get(key) if optional else node[key]
            return self._from_fields(get, k)
        try:
            decoded = self._decoder(data)
        except Exception as exc:  # noqa: BLE001 - mcap_ros2 raises struct/index errors on bad data
            raise LogError(f"{self.where}: message {k} does not decode as {self.schema_name} ({exc})") from None

        def get_attr(node: Any, key: str, optional: bool = False) -> Any:
            node = decoded if node is None else node
            return getattr(node, key, None) if optional else getattr(node, key)
        return self._from_fields(get_attr, k)

    # ---------------------------------------------------------------- batches
    def add(self, batch: MessageBatch) -> None:
        b = len(batch)
        if b == 0:
            return
        k0 = self.seen
        if self.names is None:
            first = self._decode_one(batch.payload(0), k0)
            self._check(first, k0)
            if self.kind == "fast":
                self.layout = cdr.layout_of(first)
        assert self.names is not None
        stamps, log_times, pos, vel, eff = self._slots(b)
        log_times[:] = batch.log_times
        done = np.zeros(b, dtype=bool)
        layout = self.layout
        if layout is not None:
            idx = np.flatnonzero(batch.sizes == layout.size)
            if idx.size:
                match, st, (p, v, e) = cdr.decode_batch(batch.payload_rows(idx, layout.size), layout)
                good = idx[match]
                stamps[good], pos[good], vel[good], eff[good] = st[match], p[match], v[match], e[match]
                done[good] = True
        for i in np.flatnonzero(~done):
            msg = self._decode_one(batch.payload(int(i)), k0 + int(i))
            self._check(msg, k0 + int(i))
            stamps[i], pos[i], eff[i] = msg.stamp_ns, msg.position, msg.effort
            vel[i] = msg.velocity
        self.seen += b

    def _slots(self, b: int) -> list[np.ndarray]:
        """Arrays to decode the next b messages into: views of the preallocated store while it has room,
        else new arrays kept in ``parts``."""
        assert self.names is not None
        widths = (None, None, self.n_pos, self.n_vel, len(self.names))
        if self._store is None and self.capacity:
            self._store = [np.empty(self.capacity, dtype=np.int64) if w is None else np.empty((self.capacity, w))
                           for w in widths]
        if self._store is not None and not self.parts[0] and self._filled + b <= self.capacity:  # type: ignore[operator]
            lo, self._filled = self._filled, self._filled + b
            return [arr[lo:self._filled] for arr in self._store]
        slots = [np.empty(b, dtype=np.int64) if w is None else np.empty((b, w)) for w in widths]
        for part, arr in zip(self.parts, slots, strict=True):
            part.append(arr)
        return slots

    def arrays(self, report: ReadReport) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """(time ns, position, velocity or None, effort) of every message, in file order."""
        def take(i: int) -> np.ndarray:  # one field at a time, freeing its batches: bounded peak memory
            head = [] if self._store is None else [self._store[i][:self._filled]]
            if not self.parts[i]:
                return head[0]
            arr = np.concatenate(head + self.parts[i])
            self.parts[i].clear()
            return arr
        stamps, log_times, pos, vel, eff = (take(i) for i in range(5))
        if stamps.size > 1 and not stamps.any():
            report.count(f"log_time_used:{self.topic}", 1,
                         f"{self.topic}: every header.stamp is zero; used the MCAP log time instead")
            stamps = log_times
        return stamps, pos, (vel if self.n_vel else None), eff


def _collector_kind(channel: Channel, schema: Schema | None) -> str | None:
    """How a channel can be read as JointState: 'fast', 'generic', 'json', or None (it cannot)."""
    if channel.message_encoding == "json":
        return "json"
    if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
        return None
    text = schema.data.decode("utf-8", errors="replace")
    if cdr.is_standard_joint_state(schema.name, text):
        return "fast"
    if {"header", "name", "position", "effort"} <= _schema_fields(text):
        return "generic"
    return None


def _is_joint_state_type(channel: Channel, schema: Schema | None) -> bool:
    return schema is not None and schema.name in (cdr.JOINT_STATE, "sensor_msgs/JointState")


def _align_reference(where: str, t_ns: np.ndarray, names: tuple[str, ...], gt: _Collector,
                     report: ReadReport) -> np.ndarray | None:
    g_t, _pos, _vel, g_eff = gt.arrays(report)
    assert gt.names is not None
    missing = [nm for nm in names if nm not in gt.names]
    if missing:
        report.count("reference_missing", 1, f"ground truth {gt.topic} lacks joints {missing} "
                     f"(has {list(gt.names)}); no reference torque")
        return None
    g_eff = g_eff[:, [gt.names.index(nm) for nm in names]]
    if g_t.size == t_ns.size and np.array_equal(g_t, t_ns):
        return g_eff
    if (np.diff(g_t) < 0).any():
        k = int(np.argmax(np.diff(g_t) < 0)) + 1
        raise LogError(f"{where}: time goes backwards on {gt.topic} at message {k}; fix the ground truth")
    report.count("reference_interpolated", 1, f"ground truth {gt.topic} is on other time stamps than the "
                 "joint states; interpolated linearly (held at the ends)")
    t0 = t_ns[0]
    tq, tg = (t_ns - t0).astype(np.float64), (g_t - t0).astype(np.float64)
    return np.stack([np.interp(tq, tg, g_eff[:, j]) for j in range(len(names))], axis=1)


def read_mcap(path: str | Path, *, topic: str | None = None, ground_truth_topic: str = GROUND_TRUTH_TOPIC,
              allow_truncated: bool = False, cutoff_hz: float | None = None,
              report: ReadReport | None = None) -> JointSamples:
    """Joint samples from a ROS 2 MCAP file (see the module docstring for the rules).

    ``cutoff_hz``: low-pass of a derived velocity (Hz) when the log has none.
    """
    path = Path(path)
    report = report or ReadReport(str(path))
    schemas: dict[int, Schema] = {}
    topics: dict[str, str] = {}                       # every topic seen → schema name
    collectors: dict[str, _Collector] = {}
    by_channel: dict[int, _Collector] = {}
    strings: dict[int, str] = {}                      # channel id → encoding of /robot_description
    description: str | None = None
    metadata: dict[str, dict[str, str]] = {}
    counts = _summary_counts(path)
    scanner = McapScanner(path, report, allow_truncated=allow_truncated)
    for item in scanner:
        if isinstance(item, Schema):
            schemas[item.id] = item
        elif isinstance(item, Channel):
            schema = schemas.get(item.schema_id)
            topics[item.topic] = schema.name if schema is not None else item.message_encoding
            if item.topic == ROBOT_DESCRIPTION_TOPIC and item.topic != topic:
                strings[item.id] = item.message_encoding
                continue
            main_topic = item.topic == (topic if topic is not None else JOINT_STATES_TOPIC)
            wanted = main_topic or item.topic == ground_truth_topic or (
                topic is None and not item.topic.startswith(ESTIMATE_PREFIX) and _is_joint_state_type(item, schema))
            if not wanted:
                continue
            kind = _collector_kind(item, schema)
            if kind is None:
                if main_topic:
                    raise LogError(
                        f"{path}: topic {item.topic} has {topics[item.topic]} ({item.message_encoding}), "
                        f"not {cdr.JOINT_STATE} (CDR or JSON with header, name, position, effort); "
                        "choose the joint-state topic")
                continue
            coll = collectors.get(item.topic)
            if coll is None:
                coll = collectors[item.topic] = _Collector(
                    path, item.topic, kind, schema, truth=item.topic == ground_truth_topic,
                    capacity=None if counts is None else counts.get(item.topic))
            by_channel[item.id] = coll
        elif isinstance(item, Metadata):
            metadata[item.name] = dict(item.metadata)
        elif isinstance(item, MessageBatch):
            for cid in np.unique(item.channel_ids):
                cid = int(cid)
                if cid in by_channel:
                    by_channel[cid].add(item.select(cid))
                elif cid in strings:
                    sub = item.select(cid)
                    data = sub.payload(len(sub) - 1)
                    where = f"{path}: topic {ROBOT_DESCRIPTION_TOPIC}"
                    if strings[cid] == "json":
                        try:
                            description = str(json.loads(data)["data"])
                        except (ValueError, KeyError, TypeError) as exc:
                            raise LogError(f"{where}: not a JSON std_msgs/String ({exc})") from None
                    else:
                        description = cdr.decode_string(data, where)

    main = _choose_topic(path, topic, ground_truth_topic, topics, collectors)
    coll = collectors[main]
    t_ns, q, qd, tau = coll.arrays(report)
    assert coll.names is not None
    ref = None
    gt = collectors.get(ground_truth_topic)
    if gt is not None and gt is not coll and gt.seen:
        ref = _align_reference(str(path), t_ns, coll.names, gt, report)
    t, t0 = relative_seconds(t_ns)
    meta: dict[str, object] = {T0_KEY: t0, "format": "mcap", "topic": main, "topics": topics,
                               "decoder": coll.kind}
    if description is not None:
        meta["robot_description"] = description
    if metadata:
        meta["mcap_metadata"] = metadata
    report.info.update({"topic": main, "messages": coll.seen, "decoder": coll.kind,
                        "complete": scanner.complete})
    return finish_samples(t, q, qd, tau, coll.names, source=f"{path} {main}", report=report, ref=ref,
                          meta=meta, record=f"message of {main}, index", cutoff_hz=cutoff_hz)


def _summary_counts(path: Path) -> dict[str, int] | None:
    """Messages per topic from the file's summary (statistics record), or None without one. Only a size
    hint for preallocation: the scan itself decides what is there."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - no or damaged summary: read without the hint
        return None
    if summary is None or summary.statistics is None:
        return None
    out: dict[str, int] = {}
    for cid, n in summary.statistics.channel_message_counts.items():
        channel = summary.channels.get(cid)
        if channel is not None and 0 < n < (1 << 31):
            out[channel.topic] = out.get(channel.topic, 0) + int(n)
    return out


def _choose_topic(path: Path, topic: str | None, gt_topic: str, topics: Mapping[str, str],
                  collectors: Mapping[str, _Collector]) -> str:
    listing = ", ".join(f"{k} ({v})" for k, v in sorted(topics.items())) or "none"
    if topic is not None:
        if topic not in collectors:
            raise LogError(f"{path}: no topic {topic}; topics: {listing}")
        chosen = topic
    elif JOINT_STATES_TOPIC in collectors:
        chosen = JOINT_STATES_TOPIC
    else:
        candidates = sorted(t for t in collectors if t != gt_topic)
        if not candidates:
            raise LogError(f"{path}: no {cdr.JOINT_STATE} topic; topics: {listing}; choose one with --topic")
        if len(candidates) > 1:
            raise LogError(f"{path}: several JointState topics {candidates}; choose one with --topic")
        chosen = candidates[0]
    if collectors[chosen].seen == 0:
        raise LogError(f"{path}: topic {chosen} has no messages")
    return chosen
