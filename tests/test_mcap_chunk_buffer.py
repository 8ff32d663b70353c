"""The reused chunk buffer (:mod:`fto_fmi.logs.chunk_buffer`) and the scanner that decompresses into it.

Every message of MCAP files written by the ``mcap`` library's own writer (zstd, lz4, uncompressed; chunks
of ~3 MiB, over a huge page, and of varying size) and by ``rosbags`` (zstd chunks just over 1 MiB) reads the
same — channel, log time and payload bytes — through :class:`~fto_fmi.logs.mcap_scan.McapScanner` with the
reused buffers (in line and with worker threads) as through the ``mcap`` library's reader; a damaged chunk
raises the same one-line error with the reused buffers as without. Refilling a buffer costs no page fault.
"""

from __future__ import annotations

import resource
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.errors import LogError
from fto_fmi.logs.chunk_buffer import HUGE_PAGE, SMALL, ChunkBuffer
from fto_fmi.logs.mcap_scan import MESSAGE_HEADER, McapScanner, MessageBatch, chunk_header

T0 = 1_767_225_600 * 1_000_000_000


def _payloads(n: int) -> list[bytes]:
    """n messages' bytes: 150–400 random bytes each (chunks then differ in size by a few hundred bytes)."""
    rng = np.random.default_rng(7)
    ends = np.cumsum(rng.integers(150, 400, size=n))
    blob = rng.integers(0, 256, size=int(ends[-1]), dtype=np.uint8).tobytes()
    return [blob[a:b] for a, b in zip(np.concatenate([[0], ends[:-1]]).tolist(), ends.tolist(), strict=True)]


def _write_mcap(path: Path, compression: str, n: int = 30_000, chunk_size: int = 3 << 20) -> Path:
    """The ``mcap`` library's writer: two channels interleaved, chunks of ``chunk_size`` bytes."""
    from mcap.writer import CompressionType, Writer

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=kind)
        w.start()
        schema = w.register_schema("raw", "raw", b"")
        chans = [w.register_channel(topic, "raw", schema) for topic in ("/a", "/b")]
        for k, data in enumerate(_payloads(n)):
            w.add_message(chans[k % 3 == 0], log_time=T0 + k * 1000, data=data, publish_time=T0 + k * 1000)
        w.finish()
    return path


def _write_rosbags(folder: Path, n: int = 12_000) -> Path:
    """A rosbag2 MCAP written by ``rosbags`` (its own MCAP writer, zstd chunks of just over 1 MiB)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("/blob", "std_msgs/msg/String", typestore=ts)
        for k, data in enumerate(_payloads(n)):
            writer.write(conn, T0 + k * 1000, data)
    (mcap,) = folder.glob("*.mcap")
    return mcap


def _chunk_sizes(path: Path) -> list[tuple[int, str]]:
    """(uncompressed size, compression) of each chunk, through the ``mcap`` library's reader."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as fh:
        records = StreamReader(fh, skip_magic=False, emit_chunks=True).records
        return [(r.uncompressed_size, r.compression) for r in records if isinstance(r, Chunk)]


def _reference(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time ns, payload) of every message, in file order, by the ``mcap`` library's reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return [(ch.topic, m.log_time, bytes(m.data))
                for _s, ch, m in make_reader(fh).iter_messages(log_time_order=False)]


def _scanned(path: Path, **kw: object) -> list[tuple[str, int, bytes]]:
    """The same through :class:`McapScanner` (payloads copied out before the next item overwrites them)."""
    from mcap.records import Channel

    topics: dict[int, str] = {}
    out: list[tuple[str, int, bytes]] = []

    for item in McapScanner(path, **kw):  # type: ignore[arg-type]
        if isinstance(item, Channel):
            topics[item.id] = item.topic
        elif isinstance(item, MessageBatch):
            out += [(topics[int(item.channel_ids[i])], int(item.log_times[i]), item.payload(i))
                    for i in range(len(item))]
    return out


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("chunk_buffer")
    made = {c: _write_mcap(root / f"{c}.mcap", c) for c in ("zstd", "lz4", "none")}
    made["rosbags"] = _write_rosbags(root / "bag")
    return made


@pytest.fixture(scope="module")
def library_view(logs: dict[str, Path]) -> Callable[[str], tuple[list[tuple[int, str]], list[tuple[str, int, bytes]]]]:
    """What the ``mcap`` library reads of a log (its chunk sizes, its messages), read once per log for the
    tests of every thread count."""
    seen: dict[str, tuple[list[tuple[int, str]], list[tuple[str, int, bytes]]]] = {}

    def view(name: str) -> tuple[list[tuple[int, str]], list[tuple[str, int, bytes]]]:
        if name not in seen:
            seen[name] = (_chunk_sizes(logs[name]), _reference(logs[name]))
        return seen[name]

    return view


@pytest.mark.parametrize("name", ["zstd", "lz4", "none", "rosbags"])
@pytest.mark.parametrize("threads", [0, 2])
def test_every_message_reads_as_the_mcap_library_reads_it(logs: dict[str, Path], library_view, name: str,  # noqa: ANN001
                                                           threads: int) -> None:
    path = logs[name]
    sizes, ref = library_view(name)
    # the files exercise the buffer: several chunks of different sizes, past SMALL (and a huge page for mcap's)
    assert len(sizes) >= 3 and len({s for s, _c in sizes}) >= 2
    assert max(s for s, _c in sizes) >= (SMALL if name == "rosbags" else HUGE_PAGE)
    assert {c for _s, c in sizes} == {"zstd" if name == "rosbags" else ("" if name == "none" else name)}
    assert len(ref) == (12_000 if name == "rosbags" else 30_000)
    assert _scanned(path, reuse_buffer=True, threads=threads) == ref
    assert _scanned(path, reuse_buffer=False, threads=threads) == ref


def _damage(src: Path, dst: Path, which: int, crc_only: bool) -> int:
    """A copy of ``src`` with chunk ``which``'s compressed bytes flipped in the middle (``crc_only``: in its
    CRC field instead); returns that chunk's file offset."""
    import struct

    data = bytearray(src.read_bytes())
    pos, seen = 8, 0
    while True:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:
            if seen == which:
                head = chunk_header(memoryview(data)[pos + 9:pos + 9 + length])
                if crc_only:
                    data[pos + 9 + 24] ^= 0xFF
                else:
                    mid = pos + 9 + head.data_start + head.data_len // 2
                    data[mid:mid + 64] = bytes(64)
                dst.write_bytes(bytes(data))
                return pos
            seen += 1
        pos += 9 + length


@pytest.mark.parametrize("crc_only", [False, True])
@pytest.mark.parametrize("threads", [0, 2])
def test_a_damaged_chunk_raises_the_same_error_with_the_reused_buffer(logs: dict[str, Path], tmp_path: Path,
                                                                       crc_only: bool, threads: int) -> None:
    bad = tmp_path / "bad.mcap"
    pos = _damage(logs["zstd"], bad, 2, crc_only)
    errors, counts = [], []
    for reuse in (False, True):
        n = 0
        with pytest.raises(LogError) as info:
            for item in McapScanner(bad, reuse_buffer=reuse, threads=threads):
                n += isinstance(item, MessageBatch)
        errors.append(str(info.value))
        counts.append(n)
    assert errors[0] == errors[1]
    assert counts[0] == counts[1] == 2  # the two chunks before it, then the error
    assert errors[0].startswith(f"{bad}: chunk at byte {pos}: ")
    if crc_only:
        assert errors[0].endswith("CRC mismatch; the file is damaged")
    else:  # zstd refuses it, or it inflates to other bytes or another size
        assert any(why in errors[0] for why in ("chunk does not decompress (zstd: ", "CRC mismatch",
                                                "decompressed to"))


def test_buffer_capacity_grows_in_huge_pages_and_is_kept_for_a_slightly_longer_chunk() -> None:
    buf = ChunkBuffer()
    assert len(buf.view(0)) == 0
    small = buf.view(1000)
    assert len(small) == 1000 and buf.capacity == 1000 and isinstance(small.obj, bytearray)
    size = (4 << 20) + 22  # a recorder's 4 MiB chunk and its record overheads
    first = buf.view(size)
    assert len(first) == size and not first.readonly
    assert buf.capacity == 6 << 20  # whole huge pages
    first[:] = b"\x01" * size
    again = buf.view(size + 300)  # the next chunk a few bytes longer: the same buffer
    assert buf.capacity == 6 << 20
    assert again[:size] == first  # (one storage: the next chunk overwrites the last)
    bigger = buf.view((6 << 20) + 1)
    assert len(bigger) == (6 << 20) + 1 and buf.capacity == 8 << 20


@pytest.mark.skipif(not hasattr(resource, "RUSAGE_THREAD"), reason="per-thread fault counts are Linux's")
def test_refilling_the_buffer_takes_no_page_fault() -> None:
    buf = ChunkBuffer()
    size = (4 << 20) + 22
    np.frombuffer(buf.view(size), dtype=np.uint8)[:] = 1  # the first fill faults the pages in
    before = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
    for value in (2, 3, 4):
        np.frombuffer(buf.view(size - value), dtype=np.uint8)[:] = value
    faults = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - before
    # three refills of 4 MiB in fresh buffers would take >= 3 * 1024 faults; a few for NumPy's own objects
    assert faults < 64
    assert bytes(buf.view(8)) == b"\x04" * 8


def test_scanned_payload_offsets_are_records(logs: dict[str, Path]) -> None:
    """(the batches' offsets point at message records in the reused buffer: opcode 0x05)"""
    for item in McapScanner(logs["zstd"], reuse_buffer=True, threads=2):
        if isinstance(item, MessageBatch):
            assert (item.buf[item.offsets] == 0x05).all()
            assert (item.offsets + MESSAGE_HEADER + item.sizes <= item.buf.size).all()
