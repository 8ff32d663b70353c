"""The overlay's MCAP writer: JointState records built a whole chunk at a time (one reused buffer, fixed-size
records) give a file that independent readers accept — the ``mcap`` library (summary, statistics, chunk CRCs),
``mcap-ros2-support`` and ``rosbags`` (decoding, byte-equal payloads), and message indexes that point at
every record of their chunk."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbag_support import TS, joint_state

from fto_fmi.analysis.sinks.overlay import OVERLAY_ZSTD_PARAMS
from fto_fmi.errors import ParameterError
from fto_fmi.logs.mcap_io import McapWriter

T0 = 1_767_225_600 * 1_000_000_000
NAMES = ("shoulder", "elbow")


def _stamps(n: int, seed: int, shuffle: bool = False) -> np.ndarray:
    """1 kHz stamps (ns) with jitter; ``shuffle``: a few neighbours swapped (log times out of order)."""
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n, dtype=np.int64) * 1_000_000 + rng.integers(0, 400_000, n)
    if shuffle and n > 1:
        for k in rng.choice(n - 1, size=n // 50, replace=False):
            t[k], t[k + 1] = t[k + 1], t[k]
    return t


def _write(path: Path, n_a: int, n_b: int, split: int | None = 300, **kw: object
           ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A file as the overlay writes one: a message first, two JointState topics of fixed-size records, the
    first in two calls (the second call tops the chunk in progress up, as the analysis in chunks writes),
    another message after; returns topic → (log times, effort)."""
    rng = np.random.default_rng(7)
    a_t, b_t = _stamps(n_a, 1), _stamps(n_b, 2, shuffle=True)
    a_e, b_e = rng.normal(size=(n_a, 2)), rng.normal(size=(n_b, 2))
    all_t = np.concatenate([a_t, b_t])
    with McapWriter(path, **kw) as w:  # type: ignore[arg-type]
        w.write_string("/robot_description", T0, "<robot name='two'/>")
        for part in ((slice(0, n_a),) if split is None else (slice(0, split), slice(split, n_a))):
            w.write_joint_states("/fto/FTO/tau_ext", a_t[part], NAMES, np.zeros((n_a, 0))[part], None, a_e[part])
        w.write_joint_states("/fto/GMO/tau_ext", b_t, NAMES, np.zeros((n_b, 0)), None, b_e)
        w.write_string("/fto/note", int(all_t.max()), "done")
    return {"/fto/FTO/tau_ext": (a_t, a_e), "/fto/GMO/tau_ext": (b_t, b_e)}


@pytest.mark.parametrize("kw", [{"chunk_size": 4096, "crc": True, "zstd_params": OVERLAY_ZSTD_PARAMS},
                                {"chunk_size": 3000, "crc": True, "compression": "lz4"},
                                {"chunk_size": 1 << 20, "crc": False, "zstd_params": OVERLAY_ZSTD_PARAMS}])
def test_chunked_joint_states_read_back_everywhere(tmp_path: Path, kw: dict[str, object]) -> None:
    path = tmp_path / "overlay.mcap"
    written = _write(path, 1000, 777, **kw)
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        got: dict[str, list[tuple[int, bytes, list[float]]]] = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic.endswith("tau_ext"):
                assert tuple(decoded.name) == NAMES
                got.setdefault(channel.topic, []).append((message.log_time, bytes(message.data),
                                                          list(decoded.effort)))
        stats = summary.statistics
        counts = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
    assert counts == {"/robot_description": 1, "/fto/FTO/tau_ext": 1000, "/fto/GMO/tau_ext": 777, "/fto/note": 1}
    assert stats.message_count == 1779 and stats.chunk_count == len(summary.chunk_indexes)
    all_t = np.concatenate([t for t, _e in written.values()])
    assert (stats.message_start_time, stats.message_end_time) == (T0, int(all_t.max()))
    if kw["chunk_size"] < 5000:
        assert stats.chunk_count > 20
    for topic, (t, effort) in written.items():
        rows = got[topic]
        assert [r[0] for r in rows] == t.tolist()           # file order = write order, on each channel
        np.testing.assert_array_equal(np.array([r[2] for r in rows]), effort)
        for k in (0, 1, len(t) // 2, len(t) - 1):           # the bytes of an independent CDR serialiser
            assert rows[k][1] == joint_state(int(t[k]), NAMES, [], None, effort[k])
    _check_chunks_and_indexes(path, bool(kw["crc"]))


def _check_chunks_and_indexes(path: Path, crc: bool) -> None:
    """Every chunk's CRC (when written) matches its records; its message indexes list every message record
    of the chunk once, by channel, in log-time order, each pointing at a record of that channel and time."""
    chunk: Chunk | None = None
    records: dict[int, tuple[int, int]] = {}
    indexed: set[int] = set()

    def close() -> None:
        assert set(records) == indexed

    with open(path, "rb") as fh:
        for rec in StreamReader(fh, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                if chunk is not None:
                    close()
                chunk, indexed = rec, set()
                if rec.compression == "zstd":
                    data = zstandard.ZstdDecompressor().decompress(rec.data, max_output_size=rec.uncompressed_size)
                elif rec.compression == "lz4":
                    import lz4.frame
                    data = lz4.frame.decompress(rec.data)
                else:
                    data = bytes(rec.data)
                assert len(data) == rec.uncompressed_size
                assert rec.uncompressed_crc == (zlib.crc32(data) if crc else 0)
                records, off = {}, 0
                while off < len(data):
                    op, length = struct.unpack_from("<BQ", data, off)
                    if op == 0x05:
                        cid, _seq, log_time = struct.unpack_from("<HIQ", data, off + 9)
                        records[off] = (cid, log_time)
                        assert rec.message_start_time <= log_time <= rec.message_end_time
                    off += 9 + length
                assert off == len(data)
            elif isinstance(rec, MessageIndex):
                assert chunk is not None
                times = [t for t, _o in rec.records]
                assert times == sorted(times)
                for t, o in rec.records:
                    assert records[o] == (rec.channel_id, t)
                    indexed.add(o)
    assert chunk is not None
    close()


def test_rosbags_opens_it_as_a_bag(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    path = tmp_path / "overlay.mcap"
    written = _write(path, 600, 500, chunk_size=2048, zstd_params=OVERLAY_ZSTD_PARAMS, crc=False)
    effort: dict[str, list[np.ndarray]] = {}
    with AnyReader([path], default_typestore=TS) as reader:
        for connection, _t, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic.endswith("tau_ext"):
                effort.setdefault(connection.topic, []).append(msg.effort)
    for topic, (t, e) in written.items():
        order = np.argsort(t, kind="stable")                # AnyReader yields in log-time order
        np.testing.assert_array_equal(np.array(effort[topic]), e[order])


def test_a_chunk_in_progress_is_topped_up_then_full_chunks_follow(tmp_path: Path) -> None:
    """Records written in two calls make the chunks one call makes (the second call first fills the chunk the
    first left in progress): full chunks of the records up to the one that reaches the chunk size."""
    width = len(joint_state(T0, NAMES, [], None, [0.0, 0.0])) + 31

    def chunks(path: Path) -> tuple[list[int], list[bytes]]:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            assert summary is not None
            return ([c.uncompressed_size for c in summary.chunk_indexes],
                    [bytes(m.data) for _s, _c, m in reader.iter_messages(log_time_order=False)])
    one, two = tmp_path / "one.mcap", tmp_path / "two.mcap"
    _write(one, 1000, 1, split=None, chunk_size=4096, compression="")
    _write(two, 1000, 1, split=300, chunk_size=4096, compression="")
    sizes, payloads = chunks(two)
    assert (sizes, payloads) == chunks(one)
    per_chunk = -(-4096 // width)
    fto = sizes[1:1 + -(-1000 // per_chunk)]  # after the chunk of /robot_description (its channel comes first)
    assert fto[:-1] == [per_chunk * width] * (len(fto) - 1) and sum(fto) == 1000 * width


def test_the_overlay_is_not_fsynced_other_mcap_files_are(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The overlay is written into the log's staging folder, published whole by a rename: no ``fsync`` of
    its own (as no other output of the folder); a plain McapWriter (the live recorder's) still flushes to
    the disk before its rename."""
    import fto_fmi.logs.mcap_io as mcap_io
    from fto_fmi.analysis.sinks.overlay import OverlayWriter

    synced: list[int] = []
    monkeypatch.setattr(mcap_io.os, "fsync", lambda fd: synced.append(fd))
    with OverlayWriter(tmp_path / "overlay.mcap") as out:
        out.estimates(NAMES, _stamps(50, 3), _stamps(50, 3), {"FTO": np.ones((50, 2))})
        out.finish([], {"FTO": {"k1": 1.0}}, {"FTO": None}, "c")
    assert synced == [] and (tmp_path / "overlay.mcap").is_file()
    _write(tmp_path / "plain.mcap", 20, 10, split=None)
    assert len(synced) == 1 and (tmp_path / "plain.mcap").is_file()


@pytest.mark.parametrize("split", [None, 333])
def test_shared_clocks_write_the_same_file(tmp_path: Path, split: int | None) -> None:
    """Several topics on the same stamps and log times (the overlay's estimates) with their records' time
    fields computed once (``joint_state_clocks``) give the file each topic's own computation gives, byte for
    byte, also with a chunk in progress topped up and out-of-order log times; clocks of another length are a
    one-line error."""
    from fto_fmi.logs.mcap_io import joint_state_clocks

    n = 2500
    stamps, logs = _stamps(n, 4), _stamps(n, 5, shuffle=True)
    effort = {name: np.random.default_rng(k).normal(size=(n, 2)) for k, name in enumerate(("FTO", "ESO", "GMO"))}

    def write(path: Path, shared: bool) -> bytes:
        clocks = joint_state_clocks(stamps, logs) if shared else None
        with McapWriter(path, chunk_size=4096, zstd_params=OVERLAY_ZSTD_PARAMS, crc=True) as w:
            w.write_string("/robot_description", T0, "<robot name='two'/>")
            for name, e in effort.items():
                parts = [slice(0, n)] if split is None or clocks is not None else [slice(0, split), slice(split, n)]
                for part in parts:
                    w.write_joint_states(f"/fto/{name}/tau_ext", stamps[part], NAMES, np.zeros((n, 0))[part], None,
                                         e[part], log_times_ns=logs[part], clocks=clocks)
        return path.read_bytes()
    assert write(tmp_path / "shared.mcap", True) == write(tmp_path / "own.mcap", False)
    _check_chunks_and_indexes(tmp_path / "shared.mcap", True)
    with McapWriter(tmp_path / "bad.mcap") as w, pytest.raises(
            ParameterError, match=r"^mcap writer: /x: clocks of 3 messages for 2 stamps$"):
        w.write_joint_states("/x", stamps[:2], NAMES, np.zeros((2, 0)), None, np.zeros((2, 2)),
                             clocks=joint_state_clocks(stamps[:3], logs[:3]))


def test_a_write_of_no_rows_with_its_columns_shaped_is_accepted(tmp_path: Path) -> None:
    """[0, n] position/effort arrays (an empty slice of a record) write nothing and are no error; the messages
    written before and after are all the file holds."""
    stamps = _stamps(4, seed=3)
    values = np.arange(8, dtype=np.float64).reshape(4, 2)
    with McapWriter(tmp_path / "o.mcap") as w:
        w.write_joint_states("/x", stamps[:2], NAMES, values[:2], None, values[:2])
        w.write_joint_states("/x", stamps[2:2], NAMES, values[2:2], None, values[2:2])
        w.write_joint_states("/x", stamps[2:], NAMES, values[2:], None, values[2:])
    with open(tmp_path / "o.mcap", "rb") as fh:
        decoded = [m.position for _s, _c, _m, m in make_reader(fh, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages()]
    assert np.array_equal(np.array(decoded), values)
