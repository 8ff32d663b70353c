"""MCAP (ROS 2) joint-state logs: :func:`read_mcap` → :class:`JointSamples`, and :class:`McapWriter`.

Reading (one pass, chunk by chunk, memory bounded by the chunk size): :func:`read_mcap` hands the file's
records to :func:`fto_fmi.logs.joint_states.read_joint_states`, whose docstring has the rules (topic,
decoders, joints by name per message, clocks, ground truth, robot description).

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
from typing import Any, NamedTuple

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
from .assemble import T0_KEY
from .joint_states import (
    ESTIMATE_PREFIX,
    GROUND_TRUTH_TOPIC,
    JOINT_STATES_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    clock_times,
    read_joint_states,
)
from .mcap_scan import MAGIC, MESSAGE_HEADER, READ_THREADS, McapScanner, MessageBatch, RawChunk
from .read_threads import read_threads
from .report import ReadReport

__all__ = ["ESTIMATE_PREFIX", "GROUND_TRUTH_TOPIC", "JOINT_STATES_TOPIC", "LIBRARY", "ROBOT_DESCRIPTION_TOPIC",
           "JointStateClocks", "McapWriter", "joint_state_clocks", "read_mcap", "seconds_to_ns"]
LIBRARY = "fto-fmi"


def seconds_to_ns(t: np.ndarray | float, t0_ns: int = 0) -> np.ndarray:
    """Times in s (relative) → int64 ns at the MCAP boundary: ``t0_ns + round(t · 10⁹)``."""
    return t0_ns + np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


# ============================================================================================== writer
_MSG_FIXED = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log_time, publish_time


def _row_items(values: np.ndarray) -> np.ndarray:
    """The rows of ``values`` [B, n] as B items of 8·n bytes (little-endian float64; copied only if not
    already C-contiguous)."""
    arr = np.ascontiguousarray(values, dtype="<f8")
    return arr.view(f"V{8 * arr.shape[1]}").reshape(-1)


class JointStateClocks(NamedTuple):
    """The time fields of B JointState message records, as the record holds them: ``times`` [B] 16-byte
    items (log time, publish time: both the log time, u64 ns), ``stamp`` [B] u64 (header.stamp: sec as
    int32 in the low half, nanosec in the high half)."""

    times: np.ndarray
    stamp: np.ndarray

    @property
    def size(self) -> int:
        return int(self.stamp.size)


def _rows(values: np.ndarray, b: int) -> np.ndarray:
    """``values`` as [b, n] float64; with no rows (b = 0) n is taken from its last axis, as ``reshape(0, -1)``
    cannot infer it."""
    arr = np.asarray(values, dtype=np.float64)
    return arr.reshape(b, -1) if b else arr.reshape(0, arr.shape[-1] if arr.ndim > 1 else 0)


def joint_state_clocks(t_ns: np.ndarray, log_ns: np.ndarray) -> JointStateClocks:
    """:class:`JointStateClocks` of header stamps ``t_ns`` [B] and log times ``log_ns`` [B] (int64 ns)."""
    times = np.empty((log_ns.size, 2), dtype="<u8")
    times[:, 0] = log_ns
    times[:, 1] = log_ns
    sec = t_ns // 1_000_000_000
    stamp = (sec.astype("<u8") & np.uint64(0xFFFF_FFFF)) | ((t_ns - sec * 1_000_000_000).astype("<u8") << np.uint64(32))
    return JointStateClocks(times.view("V16").reshape(-1), stamp)


def _zstd_compressor(level: int, params: Mapping[str, int | str] | None) -> Any:
    """A zstd compressor at ``level``, or with these compression parameters (the strategy by name)."""
    import zstandard

    if params is None:
        return zstandard.ZstdCompressor(level=level)
    kw: dict[str, Any] = {k: v for k, v in params.items() if k != "strategy"}
    if "strategy" in params:
        kw["strategy"] = getattr(zstandard, f"STRATEGY_{str(params['strategy']).upper()}")
    return zstandard.ZstdCompressor(compression_params=zstandard.ZstdCompressionParameters(**kw))


class McapWriter:
    """An MCAP file written incrementally and atomically (temp file + rename on :meth:`close`).

    Use as a context manager: on an exception inside the ``with`` block the temporary file is removed and
    nothing appears at ``path``. Messages go into zstd (or lz4 / uncompressed) chunks of about
    ``chunk_size`` bytes, written as they fill, so memory stays bounded on long recordings.
    """

    def __init__(self, path: str | Path, *, compression: str = "zstd", chunk_size: int = 1 << 20,
                 profile: str = "ros2", level: int | None = None, crc: bool = True,
                 zstd_params: Mapping[str, int | str] | None = None, durable: bool = True) -> None:
        """``level``: the zstd level (default 1; negative levels are faster, compress less); ``zstd_params``:
        zstd's compression parameters instead (keywords of ``zstandard.ZstdCompressionParameters``, the
        strategy by name, e.g. ``"fast"``); ``crc``: the chunks' CRC-32 of their records (0, "not computed"
        in the MCAP spec, without it); ``durable``: the file is flushed to the disk (``fsync``) before it
        takes its name — off for a file in a staging folder that is published whole afterwards (the
        folder's rename is what makes it appear)."""
        if compression not in ("zstd", "lz4", ""):
            raise ParameterError(f"mcap writer: compression must be 'zstd', 'lz4' or '', got {compression!r}")
        if chunk_size < 1024:
            raise ParameterError(f"mcap writer: chunk_size must be >= 1024 bytes, got {chunk_size}")
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.level = 1 if level is None else int(level)
        self.crc = bool(crc)
        self.durable = bool(durable)
        self.zstd_params = None if zstd_params is None else dict(zstd_params)
        self._zstd: Any = None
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
        self._buffer_key: tuple[bytes, int] | None = None
        self._buffer = np.zeros((0, 0), dtype=np.uint8)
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

    def write_messages(self, channel_id: int, log_times_ns: np.ndarray, payloads: Sequence[bytes]) -> None:
        """B messages of any sizes on one channel, as one batch: ``payloads`` (encoded data), ``log_times_ns``
        [B] (also the publish times)."""
        self._check_open()
        if channel_id not in self._channels:
            raise ParameterError(f"mcap writer: unknown channel id {channel_id}")
        times = np.asarray(log_times_ns, dtype=np.int64).reshape(-1)
        if times.size != len(payloads):
            raise ParameterError(f"mcap writer: {times.size} times for {len(payloads)} messages")
        if times.size == 0:
            return
        pack = _MSG_FIXED.pack
        records = [pack(0x05, 22 + len(d), channel_id, 0, t, t) + d for d, t in zip(payloads, times.tolist(),
                                                                                  strict=True)]
        sizes = np.fromiter((len(r) for r in records), dtype=np.int64, count=len(records))
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self._add(np.frombuffer(b"".join(records), dtype=np.uint8), starts,
                  np.full(times.size, channel_id, dtype=np.uint16), times)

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
                           frame_id: str = "", log_times_ns: np.ndarray | None = None,
                           clocks: JointStateClocks | None = None) -> None:
        """``sensor_msgs/msg/JointState`` (CDR) messages, one per row: header.stamp = ``t_ns`` [B] ns, log
        time = ``log_times_ns`` [B] ns (default: the stamps); position [B, n] rad, velocity [B, n] rad/s,
        effort [B, n] N·m (velocity/effort may be None). ``clocks``: :func:`joint_state_clocks` of these
        stamps and log times, computed once for several topics on the same clocks."""
        cid = self._topic_channel(topic, cdr.JOINT_STATE, "ros2msg", cdr.JOINT_STATE_MSGDEF.encode(), "cdr")
        t_ns = np.atleast_1d(np.asarray(t_ns, dtype=np.int64))
        log_ns = t_ns if log_times_ns is None else np.atleast_1d(np.asarray(log_times_ns, dtype=np.int64))
        if log_ns.shape != t_ns.shape:
            raise ParameterError(f"mcap writer: {topic}: {log_ns.size} log times for {t_ns.size} stamps")
        if (t_ns < 0).any() or (log_ns < 0).any():
            raise ParameterError(f"mcap writer: {topic}: negative time stamps; pass t0_ns to seconds_to_ns")
        b = t_ns.size
        arrays = [np.zeros((b, 0)) if a is None else _rows(a, b) for a in (position, velocity, effort)]
        layout = cdr.layout_for(frame_id, tuple(names), tuple(int(a.shape[1]) for a in arrays), True)  # type: ignore[arg-type]
        if clocks is not None and clocks.size != b:
            raise ParameterError(f"mcap writer: {topic}: clocks of {clocks.size} messages for {b} stamps")
        if b:
            self._add_joint_states(cid, layout, t_ns, log_ns, arrays, clocks)

    def _add_joint_states(self, cid: int, layout: cdr.Layout, t_ns: np.ndarray, log_ns: np.ndarray,
                          arrays: list[np.ndarray], clocks: JointStateClocks | None = None) -> None:
        """JointState message records of one channel (the batched twin of
        :func:`~fto_fmi.logs.cdr.encode_joint_states`, with the record around each message), chunk by chunk:
        the records of a whole chunk are built in one reused [rows, 31 + size] uint8 buffer that holds the
        record header and the layout's template, only the times, stamps and values written into it as
        columns of a structured view, and the chunk compressed and written from there; the chunk in
        progress is topped up and the rest (less than a chunk) left in progress, as :meth:`_add` does."""
        width = MESSAGE_HEADER + layout.size
        b = t_ns.size
        rows = -(-self.chunk_size // width)  # _add closes a chunk at the record that reaches chunk_size
        template = _MSG_FIXED.pack(0x05, 22 + layout.size, cid, 0, 0, 0) + layout.template
        # each array's rows as opaque items of 8·n bytes (a void copy per row: ~20x fewer instructions than
        # the element copies of an (f8, (n,)) field; the same bytes)
        values = [(f"v{i}", MESSAGE_HEADER + off, _row_items(arr))
                  for i, (off, arr) in enumerate(zip(layout.offsets, arrays, strict=True)) if arr.shape[1]]
        fields = np.dtype({"names": ["times", "stamp", *(v[0] for v in values)],
                           "formats": ["V16", "<u8", *(v[2].dtype for v in values)],
                           "offsets": [15, 35, *(v[1] for v in values)], "itemsize": width})

        def fill(rec: np.ndarray, sl: slice) -> None:
            view = rec.reshape(-1).view(fields)  # the same bytes as fields: one element copy per value
            both = clocks if clocks is not None else joint_state_clocks(t_ns[sl], log_ns[sl])
            view["times"] = both.times[sl] if clocks is not None else both.times
            view["stamp"] = both.stamp[sl] if clocks is not None else both.stamp
            for name, _off, arr in values:
                view[name] = arr[sl]

        def fresh(sl: slice) -> None:  # records into the chunk in progress (a new array: _add keeps a view)
            k = sl.stop - sl.start
            rec = np.empty((k, width), dtype=np.uint8)
            rec[:] = np.frombuffer(template, dtype=np.uint8)
            fill(rec, sl)
            self._add(rec.reshape(-1), np.arange(k, dtype=np.int64) * width, np.full(k, cid, dtype=np.uint16),
                      log_ns[sl], channel=cid)

        i = 0
        if self._size:
            i = min(b, -(-(self.chunk_size - self._size) // width))
            fresh(slice(0, i))
        while b - i >= rows:
            sl = slice(i, i + rows)
            buf = self._record_buffer(template, rows)
            fill(buf, sl)
            times = log_ns[sl]
            self._write_chunk(buf.reshape(-1), int(times.min()), int(times.max()),
                              {cid: [(times, np.arange(rows, dtype=np.int64) * width)]})
            self._counts[cid] = self._counts.get(cid, 0) + rows
            self._n_messages += rows
            i += rows
        if i < b:
            fresh(slice(i, b))

    def _record_buffer(self, template: bytes, rows: int) -> np.ndarray:
        """A [rows, len(template)] uint8 buffer whose every row is ``template`` but for the bytes the last
        user of the same template overwrote (the same fields: they are written again)."""
        key = (template, rows)
        if self._buffer_key != key:
            self._buffer = np.empty((rows, len(template)), dtype=np.uint8)
            self._buffer[:] = np.frombuffer(template, dtype=np.uint8)
            self._buffer_key = key
        return self._buffer

    def write_cdr(self, topic: str, log_time_ns: int, schema_name: str, msgdef: str, data: bytes) -> None:
        """One CDR message of a ros2msg type (``msgdef``: its definition text, as ``ros2 bag`` stores it)."""
        cid = self._topic_channel(topic, schema_name, "ros2msg", msgdef.encode(), "cdr")
        self.write_message(cid, int(log_time_ns), data)

    def write_samples(self, samples: JointSamples, *, topic: str = JOINT_STATES_TOPIC,
                      ground_truth_topic: str | None = GROUND_TRUTH_TOPIC, t0_ns: int | None = None) -> None:
        """A whole record: JointState on ``topic`` and, if the samples carry a reference, its τ_ext as the
        effort of a JointState on ``ground_truth_topic``. ``t0_ns`` (default ``meta["t0_ns"]`` or 0) is the
        absolute time of t = 0 s. Samples read from a ROS 2 record keep their own log times and header
        stamps (``meta["clock"]``) unless ``t0_ns`` is given."""
        clocks = clock_times(samples) if t0_ns is None else None
        if t0_ns is None:
            t0_ns = int(samples.meta.get(T0_KEY, 0))  # type: ignore[call-overload]
        t_ns, log_ns = (seconds_to_ns(samples.t, t0_ns), None) if clocks is None else (clocks[1], clocks[0])
        self.write_joint_states(topic, t_ns, samples.joint_names, samples.q, samples.qd, samples.tau,
                                log_times_ns=log_ns)
        if ground_truth_topic and samples.tau_ext_ref is not None:
            self.write_joint_states(ground_truth_topic, t_ns, samples.joint_names,
                                    np.zeros((len(samples), 0)), None, samples.tau_ext_ref, log_times_ns=log_ns)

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
        self._fh.write(struct.pack("<BQ", 0x06, len(raw.content)))
        self._fh.write(raw.content)  # the chunk's megabytes written as they are, not copied after a header
        chunk_length = self._fh.tell() - start
        index_start = self._fh.tell()
        offsets: dict[int, int] = {}
        for content in raw.indexes:
            (cid,) = struct.unpack_from("<H", content, 0)
            offsets[cid] = self._fh.tell()
            self._fh.write(struct.pack("<BQ", 0x07, len(content)))
            self._fh.write(content)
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
        self._pieces: list[np.ndarray] = []
        self._size = 0
        self._index: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        self._c_min: int | None = None
        self._c_max: int | None = None

    def _add(self, data: np.ndarray, starts: np.ndarray, channel_ids: np.ndarray, times: np.ndarray,
             channel: int | None = None) -> None:
        """Append whole records (``data`` bytes, record ``starts`` in it) to chunks, splitting as they fill;
        ``channel``: every record is on this channel (no per-chunk grouping by channel)."""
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
            self._pieces.append(data[lo:hi])  # a view: the callers never change ``data`` afterwards
            if channel is not None:
                self._index.setdefault(channel, []).append((times[i:j], starts[i:j] - lo + self._size))
                self._counts[channel] = self._counts.get(channel, 0) + j - i
            else:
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
        # (the ignore: ndarray has the buffer protocol; numpy's stubs declare __buffer__ for Python >= 3.12 only)
        raw: Any = self._pieces[0] if len(self._pieces) == 1 else b"".join(self._pieces)  # type: ignore[arg-type]
        assert self._c_min is not None and self._c_max is not None
        self._write_chunk(raw, self._c_min, self._c_max, self._index)
        self._reset_chunk()

    def _write_chunk(self, raw: Any, c_min: int, c_max: int,
                     index: Mapping[int, list[tuple[np.ndarray, np.ndarray]]]) -> None:
        """A chunk of the records ``raw`` (bytes or a uint8 array; message times from ``c_min`` to ``c_max``
        ns), compressed, then its message indexes (channel → parts of (log times, record offsets in
        ``raw``)), indexed for the summary; ``raw`` is not kept."""
        size = int(raw.nbytes) if isinstance(raw, np.ndarray) else len(raw)
        if self.compression == "zstd":
            if self._zstd is None:
                self._zstd = _zstd_compressor(self.level, self.zstd_params)
            payload = self._zstd.compress(raw)
        elif self.compression == "lz4":
            import lz4.frame
            payload = lz4.frame.compress(raw, block_size=lz4.frame.BLOCKSIZE_MAX4MB, block_linked=False)
        else:
            payload = raw
        start = self._fh.tell()
        comp = self.compression.encode()
        head = struct.pack("<QQQI", c_min, c_max, size, zlib.crc32(raw) if self.crc else 0)
        head += struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(payload))
        self._fh.write(struct.pack("<BQ", 0x06, len(head) + len(payload)))
        self._fh.write(head)
        self._fh.write(payload)
        chunk_length = self._fh.tell() - start
        index_start = self._fh.tell()
        offsets: dict[int, int] = {}
        for cid in sorted(index):
            parts = index[cid]
            t = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
            o = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
            pairs = np.empty((t.size, 2), dtype="<u8")
            if t.size < 2 or bool((t[1:] >= t[:-1]).all()):  # in time order already (the usual case)
                pairs[:, 0], pairs[:, 1] = t, o
            else:
                order = np.argsort(t, kind="stable")
                pairs[:, 0], pairs[:, 1] = t[order], o[order]
            offsets[cid] = self._fh.tell()
            self._fh.write(struct.pack("<BQHI", 0x07, 6 + pairs.nbytes, cid, pairs.nbytes))
            # written from the array: no copy of the index into bytes (the ignore: numpy's stubs declare
            # ndarray.__buffer__ for Python >= 3.12 only)
            self._fh.write(pairs)  # type: ignore[arg-type]
        self._chunk_index.append(ChunkIndex(
            message_start_time=c_min, message_end_time=c_max, chunk_start_offset=start,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=self._fh.tell() - index_start, compression=self.compression,
            compressed_size=int(payload.nbytes) if isinstance(payload, np.ndarray) else len(payload),
            uncompressed_size=size))
        self._t_min = c_min if self._t_min is None else min(self._t_min, c_min)
        self._t_max = c_max if self._t_max is None else max(self._t_max, c_max)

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
            if self.durable:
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
def read_mcap(path: str | Path, *, topic: str | None = None, ground_truth_topic: str = GROUND_TRUTH_TOPIC,
              allow_truncated: bool = False, cutoff_hz: float | None = None, joints: Sequence[str] | None = None,
              clock: str = "auto", report: ReadReport | None = None) -> JointSamples:
    """Joint samples from a ROS 2 MCAP file (rules: :mod:`fto_fmi.logs.joint_states`).

    ``joints``: the joints to take from each message (default: those of most messages); ``clock``:
    ``auto``, ``stamp`` or ``log`` (:mod:`fto_fmi.logs.clock`); ``cutoff_hz``: low-pass of a derived
    velocity (Hz) when the log has none.
    """
    path = Path(path)
    report = report or ReadReport(str(path))
    scanner = McapScanner(path, report, allow_truncated=allow_truncated, reuse_buffer=True, counts=True,
                          threads=read_threads(READ_THREADS))
    return read_joint_states(path, [(str(path), lambda _keep: scanner)], topic=topic,
                             ground_truth_topic=ground_truth_topic, joints=joints, clock=clock,
                             cutoff_hz=cutoff_hz, report=report, fmt="mcap", complete=lambda: scanner.complete)
