"""The MCAP JointState read's fast paths against the general decoders, on logs of independent writers.

Fast paths: the strided batch decoder (one structured view per run of messages of one layout, NumPy) and
the scanner's worker threads (chunks decompressed, CRC-checked and located through their message indexes
ahead of their use). The general decoders: mcap-ros2-support's per-message CDR decoder (the collector's
``generic`` kind) and the scanner without workers. Logs are written by mcap-ros2-support's writer and by
``rosbags``, with layouts that must take the fallback inside a chunk: a joint renamed, a third joint
(longer arrays), an empty effort, an empty velocity, another frame id (other string padding); values
include NaN, -0.0 and infinities, compared bit for bit. Damage (a chunk that does not decompress, one
failing its CRC, a cut file) gives the same first one-line error with workers as without, after the
same items.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Iterator
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from mcap.records import Channel, Schema

from fto_fmi.errors import LogError
from fto_fmi.logs import cdr, read_mcap
from fto_fmi.logs.joint_states import JointStateCollector, decode_ahead
from fto_fmi.logs.mcap_scan import McapScanner, MessageBatch
from fto_fmi.logs.report import ReadReport

T0 = 1_767_225_600 * 1_000_000_000
N = 1200


def _row(k: int, special: bool = True) -> tuple[str, list[str], list[float], list[float], list[float]]:
    """Message k: (frame id, names, position, velocity, effort), the layout changing inside chunks
    (``special``: NaN, -0.0 and infinity in some)."""
    rng = np.random.default_rng(k)
    names = ["a", "b"]
    frame = ""
    if 300 <= k < 310:
        names = ["a", "c"]                      # renamed: same byte length, other structural bytes
    elif 410 <= k < 470:
        names = ["a", "b", "g"]                 # a gripper joint: longer arrays
    elif 600 <= k < 640:
        frame = "base_link"                     # another frame id: other string padding
    elif 800 <= k < 805:
        frame = "arm"
    n = len(names)
    pos = rng.normal(size=n).tolist()
    vel = [] if 700 <= k < 720 else rng.normal(size=n).tolist()
    eff = [] if 900 <= k < 930 else rng.normal(size=n).tolist()
    if special and k % 97 == 5:  # special values, kept bit for bit
        pos[0], vel[-1:] = float("nan"), [-0.0] * len(vel[-1:])
        eff[:1] = [float("inf")] * len(eff[:1])
    return frame, names, pos, vel, eff


def _write_ros2(path: Path, compression: str) -> Path:
    """mcap-ros2-support's writer (its own CDR encoder), 4 KiB chunks: ~30 messages each."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer as Ros2Writer

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    with open(path, "wb") as fh:
        w = Ros2Writer(fh, chunk_size=4096, compression=kind)
        schema = w.register_msgdef(cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF)
        for k in range(N):
            t_ns = T0 + k * 1_000_000
            frame, names, pos, vel, eff = _row(k)
            msg = {"header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": frame},
                   "name": names, "position": pos, "velocity": vel, "effort": eff}
            w.write_message("/joint_states", schema, msg, log_time=t_ns)
            if k % 3 == 0:  # a second topic interleaved: runs of one channel with gaps
                w.write_message("/ground_truth/tau_ext", schema, {**msg, "position": [], "velocity": []},
                                log_time=t_ns)
        w.finish()
    return path


def _write_rosbags(folder: Path) -> Path:
    """A rosbag2 MCAP written by ``rosbags`` (its own CDR serialiser and MCAP writer); returns the file."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState, Header, Time = (ts.types[t] for t in (cdr.JOINT_STATE, "std_msgs/msg/Header",
                                                     "builtin_interfaces/msg/Time"))
    writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        conn = writer.add_connection("/joint_states", cdr.JOINT_STATE, typestore=ts)
        for k in range(N):
            t_ns = T0 + k * 1_000_000
            frame, names, pos, vel, eff = _row(k)
            msg = JointState(Header(Time(t_ns // 10**9, t_ns % 10**9), frame), names,
                             *(np.asarray(v, dtype=np.float64) for v in (pos, vel, eff)))
            writer.write(conn, t_ns, bytes(ts.serialize_cdr(msg, cdr.JOINT_STATE)))
    (mcap,) = folder.glob("*.mcap")
    return mcap


def _collect(path: Path, kind: str, threads: int, ahead: list[int] | None = None
             ) -> dict[str, JointStateCollector]:
    """Every JointState topic of ``path`` through collectors of ``kind`` ('fast' or 'generic'), the
    workers decoding ahead as ``read_joint_states`` has them; ``ahead`` gets the messages they decoded."""
    collectors: dict[str, JointStateCollector] = {}
    by_channel: dict[int, JointStateCollector] = {}
    schemas: dict[int, Schema] = {}
    report = ReadReport(str(path))
    scanner = McapScanner(path, report, reuse_buffer=True, threads=threads)
    scanner.prepare = partial(decode_ahead, by_channel)
    for item in scanner:
        if isinstance(item, MessageBatch) and ahead is not None:
            ahead.append(sum(len(sub) for sub in {id(b): b for b in (item, *item.selected.values())}.values()
                             if sub.prepared is not None))
        if isinstance(item, Schema):
            schemas[item.id] = item
        elif isinstance(item, Channel):
            schema = schemas[item.schema_id]
            by_channel[item.id] = collectors.setdefault(
                item.topic, JointStateCollector(str(path), item.topic, kind, schema))
        elif isinstance(item, MessageBatch):
            for cid in np.unique(item.channel_ids).tolist():
                by_channel[cid].add(item.select(cid), report)
    return collectors


def _groups(coll: JointStateCollector) -> dict[tuple, tuple[bytes, ...]]:
    """Each message shape's (index, stamps, log times, position, velocity, effort) in message order (a
    shape in two byte layouts in one batch is stored layout by layout: the reader sorts by index too), as
    raw bytes."""
    out = {}
    for key, g in coll.groups.items():
        arrays = g.arrays()
        order = np.argsort(arrays[0], kind="stable")
        out[key] = tuple(np.ascontiguousarray(a[order]).tobytes() for a in arrays)
    return out


def _assert_fast_equals_general(path: Path, monkeypatch: pytest.MonkeyPatch, ahead_expected: bool) -> None:
    """``ahead_expected``: the workers get chunks to decompress after the first layouts are known (else
    nothing is decoded ahead: chunks stored uncompressed need no worker, a one-chunk log's first chunk
    comes before any layout is known)."""
    one_by_one = []
    real = cdr.parse_joint_state

    def counting(data: bytes, where: str = "") -> cdr.JointStateMessage:
        one_by_one.append(where)
        return real(data, where)

    monkeypatch.setattr(cdr, "parse_joint_state", counting)
    ahead: list[int] = []
    fast = _collect(path, "fast", threads=2, ahead=ahead)
    monkeypatch.undo()
    general = _collect(path, "generic", threads=0)
    assert fast.keys() == general.keys() and fast
    for topic in fast:
        assert fast[topic].kind == "fast" and general[topic].kind == "generic"
        assert fast[topic].seen == general[topic].seen
        got, want = _groups(fast[topic]), _groups(general[topic])
        assert got.keys() == want.keys(), topic
        assert len(want) >= 2 if topic == "/ground_truth/tau_ext" else len(want) >= 5
        for key in want:
            assert got[key] == want[key], (topic, key)
    # the fallback took only the messages whose layout was new in their batch; the rest went strided,
    # most of them decoded ahead by the workers
    total = sum(c.seen for c in fast.values())
    assert 0 < len(one_by_one) < total // 10
    assert sum(ahead) > total // 2 if ahead_expected else sum(ahead) == 0


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_fast_read_equals_mcap_ros2_decoder_on_its_writers_log(tmp_path: Path, compression: str,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    _assert_fast_equals_general(_write_ros2(tmp_path / "ros2.mcap", compression), monkeypatch,
                                compression != "none")


def test_fast_read_equals_mcap_ros2_decoder_on_a_rosbags_log(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    path = _write_rosbags(tmp_path / "bag")
    assert sum(1 for item in McapScanner(path) if isinstance(item, MessageBatch)) == 1  # one chunk
    _assert_fast_equals_general(path, monkeypatch, False)


def test_read_mcap_with_workers_equals_without(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The whole read (joints by name through a rename and a gripper joint) with and without workers."""
    from fto_fmi.logs import mcap_io

    path = tmp_path / "ros2.mcap"
    with open(path, "wb") as fh:
        from mcap_ros2.writer import Writer as Ros2Writer

        w = Ros2Writer(fh, chunk_size=4096)
        schema = w.register_msgdef(cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF)
        for k in range(N):
            t_ns = T0 + k * 1_000_000
            _frame, names, pos, vel, eff = _row(k if not 700 <= k < 720 and not 900 <= k < 930 else 0, False)
            w.write_message("/joint_states", schema, {
                "header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": ""},
                "name": names, "position": pos, "velocity": vel, "effort": eff}, log_time=t_ns)
        w.finish()
    results = []
    for threads in (0, 2):
        monkeypatch.setattr(mcap_io, "READ_THREADS", threads)
        results.append(read_mcap(path, joints=["a"]))
    a, b = results
    assert a.t.size == N
    for name in ("t", "q", "qd", "tau"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert a.meta["clock"]["stamp_ns"].tobytes() == b.meta["clock"]["stamp_ns"].tobytes()


# ------------------------------------------------------------------------------------------ damage
def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(record start, record length) of every chunk record of an MCAP file's data section."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:
            out.append((pos, length))
        if opcode == 0x02:
            break
        pos += 9 + length
    return out


def _damage_zstd(data: bytearray, at: int, magic: bool) -> None:
    """Damage the compressed bytes of the chunk record starting at ``at``: its zstd magic number (it no
    longer decompresses) or bytes inside the frame (decompresses to other records, or not at all)."""
    clen = struct.unpack_from("<I", data, at + 9 + 28)[0]
    start = at + 9 + 40 + clen
    for k in range(0, 2) if magic else range(16, 80):
        data[start + k] ^= 0x5A


def _recompressed_with_a_flipped_byte(data: bytes, chunk: int) -> bytes:
    """The file with chunk ``chunk``'s records changed in one byte and compressed again (its header's
    CRC, of the original records, now fails); later records move, which a sequential read does not mind."""
    import zstandard

    at, length = _chunks(data)[chunk]
    content = data[at + 9:at + 9 + length]
    clen = struct.unpack_from("<I", content, 28)[0]
    head = content[:40 + clen - 8]
    records = bytearray(zstandard.ZstdDecompressor().decompress(content[40 + clen:],
                                                                  max_output_size=1 << 24))
    records[len(records) // 2] ^= 0x01
    packed = zstandard.ZstdCompressor().compress(bytes(records))
    new = head + struct.pack("<Q", len(packed)) + packed
    return data[:at] + struct.pack("<BQ", 0x06, len(new)) + new + data[at + 9 + length:]


def _scan(path: Path, threads: int, **kw: object) -> tuple[list[tuple[str, int]], str | None]:
    """The items a scan yields (kind, messages) and its error (None: it ended)."""
    items: list[tuple[str, int]] = []
    try:
        for item in McapScanner(path, reuse_buffer=True, threads=threads, **kw):  # type: ignore[arg-type]
            items.append((type(item).__name__, len(item) if isinstance(item, MessageBatch) else 0))
    except LogError as exc:
        return items, str(exc)
    return items, None


def _workers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("mcap-inflate")]


def _many_chunks(path: Path) -> bytes:
    _write_ros2(path, "zstd")
    data = path.read_bytes()
    assert len(_chunks(data)) >= 12
    return data


def test_first_damaged_chunk_is_the_error_with_workers_as_without(tmp_path: Path) -> None:
    """Two damaged chunks (the 4th does not decompress, the 9th is scrambled): the workers have seen both
    ahead, yet the error is the 4th's, today's one line, after the same items; no worker is left."""
    path = tmp_path / "damaged.mcap"
    data = bytearray(_many_chunks(path))
    chunks = _chunks(bytes(data))
    _damage_zstd(data, chunks[3][0], magic=True)
    _damage_zstd(data, chunks[8][0], magic=False)
    path.write_bytes(bytes(data))
    inline, inline_error = _scan(path, 0)
    pooled, pooled_error = _scan(path, 2)
    assert inline_error is not None and f"chunk at byte {chunks[3][0]}: chunk does not decompress (zstd" in \
        inline_error and inline_error.endswith("the file is damaged")
    assert pooled_error == inline_error and pooled == inline
    assert sum(n for _kind, n in pooled) > 0  # the chunks before it were read
    with pytest.raises(LogError) as caught:
        read_mcap(path)
    assert str(caught.value) == inline_error and "\n" not in inline_error
    assert not _workers()


def test_a_crc_mismatch_found_by_a_worker_is_todays_error(tmp_path: Path) -> None:
    path = tmp_path / "crc.mcap"
    data = _many_chunks(path)
    chunks = _chunks(data)
    path.write_bytes(_recompressed_with_a_flipped_byte(data, 5))
    inline, inline_error = _scan(path, 0)
    pooled, pooled_error = _scan(path, 2)
    assert inline_error == f"{path}: chunk at byte {chunks[5][0]}: CRC mismatch; the file is damaged"
    assert pooled_error == inline_error and pooled == inline
    assert not _workers()


def test_a_cut_file_reads_alike_with_workers(tmp_path: Path) -> None:
    """Cut inside the 7th chunk: the same error (bytes, messages before it), and with allow_truncated the
    same items and counted warning."""
    path = tmp_path / "cut.mcap"
    data = _many_chunks(path)
    at, length = _chunks(data)[6]
    path.write_bytes(data[:at + 9 + length // 2])
    inline, inline_error = _scan(path, 0)
    pooled, pooled_error = _scan(path, 2)
    assert inline_error is not None and "file ends inside a record" in inline_error
    assert pooled_error == inline_error and pooled == inline
    reports = []
    for threads in (0, 2):
        report = ReadReport(str(path))
        items = [type(i).__name__ for i in McapScanner(path, report, allow_truncated=True, threads=threads)]
        reports.append((items, dict(report.counters), list(report.warnings)))
    assert reports[0] == reports[1] and reports[0][1] == {"truncated": 1}
    assert not _workers()


def test_a_scan_left_early_stops_its_workers(tmp_path: Path) -> None:
    path = tmp_path / "early.mcap"
    _many_chunks(path)
    scan: Iterator[object] = iter(McapScanner(path, reuse_buffer=True, threads=2))
    first_batch = next(item for item in scan if isinstance(item, MessageBatch))
    assert len(first_batch) and _workers()
    scan.close()  # type: ignore[attr-defined]
    assert not _workers()


def test_a_failing_head_start_hook_changes_nothing(tmp_path: Path) -> None:
    """A reader's worker-side hook that raises (here after marking the batch) costs only its head start:
    the items are the same as without workers, none keeps the hook's mark."""
    path = tmp_path / "hook.mcap"
    _many_chunks(path)
    calls = []

    def failing(batch: MessageBatch) -> None:
        calls.append(len(batch))
        batch.prepared = "half done"
        raise RuntimeError("hook failed")

    scanner = McapScanner(path, reuse_buffer=True, threads=2)
    scanner.prepare = failing
    got = []
    for item in scanner:
        if isinstance(item, MessageBatch):
            assert item.prepared is None
            got.append((item.offsets.tobytes(), item.channel_ids.tobytes(), item.sizes.tobytes()))
    want = [(i.offsets.tobytes(), i.channel_ids.tobytes(), i.sizes.tobytes())
            for i in McapScanner(path, reuse_buffer=True) if isinstance(i, MessageBatch)]
    assert got == want and 0 < len(calls) <= len(want)  # (chunks before their channels are known: in line)
    assert not _workers()
