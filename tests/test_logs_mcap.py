"""MCAP: round trips through the project's writer and reader, agreement with mcap / mcap-ros2-support
(their reader decodes what we write; we read what their writer writes), fast path vs fallback decoder,
JSON channels, ground truth, robot description, copying, atomic output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from fto_fmi.errors import LogError
from fto_fmi.logs import McapWriter, open_log, read_mcap, seconds_to_ns
from fto_fmi.logs.cdr import JOINT_STATE, JOINT_STATE_MSGDEF, parse_joint_state
from fto_fmi.samples import JointSamples

T0 = 1_767_225_600 * 1_000_000_000


def record(n: int = 700, seed: int = 3) -> JointSamples:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    return JointSamples(t, rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), rng.normal(size=(n, 2)),
                        ("joint1", "joint2"), rng.normal(size=(n, 2)), source="rng")


def assert_same(a: JointSamples, b: JointSamples, *, ref: bool = True) -> None:
    assert a.joint_names == b.joint_names
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    for name in ("q", "qd", "tau") + (("tau_ext_ref",) if ref else ()):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
@pytest.mark.parametrize("chunk_size", [1024, 1 << 20])
def test_round_trip(tmp_path: Path, compression: str, chunk_size: int) -> None:
    s = record()
    path = tmp_path / "rt.mcap"
    with McapWriter(path, compression=compression, chunk_size=chunk_size) as w:
        w.write_samples(s, t0_ns=T0)
    back = read_mcap(path)
    assert_same(s, back)
    assert back.meta["t0_ns"] == T0
    assert back.meta["read_report"].counters == {}


def test_reference_reader_decodes_what_we_write(tmp_path: Path) -> None:
    s = record(300)
    path = tmp_path / "ours.mcap"
    with McapWriter(path, chunk_size=2048) as w:
        w.write_samples(s, t0_ns=T0)
        w.add_metadata("observer", {"K1": "200"})
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 2 * len(s)
        assert len(summary.chunk_indexes) > 2
        rows = [(c.topic, m.log_time, d) for _s, c, m, d in reader.iter_decoded_messages(log_time_order=False)]
        assert [md.metadata for md in reader.iter_metadata()] == [{"K1": "200"}]
    js = [(t, d) for topic, t, d in rows if topic == "/joint_states"]
    gt = [d for topic, _t, d in rows if topic == "/ground_truth/tau_ext"]
    assert len(js) == len(gt) == len(s)
    np.testing.assert_array_equal([d.position for _t, d in js], s.q)
    np.testing.assert_array_equal([d.velocity for _t, d in js], s.qd)
    np.testing.assert_array_equal([d.effort for _t, d in js], s.tau)
    np.testing.assert_array_equal([d.effort for d in gt], s.tau_ext_ref)
    stamps = [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for _t, d in js]
    np.testing.assert_array_equal(stamps, seconds_to_ns(s.t, T0))
    assert [t for t, _d in js] == stamps
    assert {tuple(d.name) for _t, d in js} == {("joint1", "joint2")}


def _ros2_file(path: Path, s: JointSamples, schema_name: str = JOINT_STATE, msgdef: str = JOINT_STATE_MSGDEF,
               extra: dict[str, object] | None = None, chunk_size: int = 4096) -> None:
    with open(path, "wb") as fh:
        w = Ros2Writer(fh, chunk_size=chunk_size)
        schema = w.register_msgdef(schema_name, msgdef)
        for k, t_ns in enumerate(seconds_to_ns(s.t, T0)):
            sec, nsec = divmod(int(t_ns), 10**9)
            msg = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "base"},
                   "name": list(s.joint_names), "position": s.q[k].tolist(), "velocity": s.qd[k].tolist(),
                   "effort": s.tau[k].tolist()} | (extra or {})
            w.write_message("/joint_states", schema, msg, log_time=int(t_ns))
        w.finish()


def test_we_read_what_the_reference_writer_writes(tmp_path: Path) -> None:
    s = record(500)
    path = tmp_path / "ros2.mcap"
    _ros2_file(path, s)
    back = read_mcap(path)
    assert back.meta["decoder"] == "fast"
    assert_same(s, back, ref=False)


def test_fallback_decoder_agrees_with_fast_path(tmp_path: Path) -> None:
    s = record(200)
    custom = ("std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
              "float64[] effort\nfloat32 temperature\n" + JOINT_STATE_MSGDEF.split("\n", 5)[5])
    _ros2_file(tmp_path / "std.mcap", s)
    _ros2_file(tmp_path / "custom.mcap", s, "my_msgs/msg/ArmState", custom, {"temperature": 31.5})
    fast, slow = read_mcap(tmp_path / "std.mcap"), read_mcap(tmp_path / "custom.mcap", topic="/joint_states")
    assert (fast.meta["decoder"], slow.meta["decoder"]) == ("fast", "generic")
    assert_same(fast, slow, ref=False)


def test_json_channel(tmp_path: Path) -> None:
    s = record(120)
    path = tmp_path / "json.mcap"
    with McapWriter(path) as w:
        for k, t_ns in enumerate(seconds_to_ns(s.t, T0)):
            sec, nsec = divmod(int(t_ns), 10**9)
            w.write_json("/joint_states", int(t_ns), {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""},
                "name": list(s.joint_names), "position": s.q[k].tolist(), "velocity": s.qd[k].tolist(),
                "effort": s.tau[k].tolist()}, schema_name=JOINT_STATE)
    back = read_mcap(path)
    assert back.meta["decoder"] == "json"
    assert_same(s, back, ref=False)


def test_incremental_writes_equal_one_batch(tmp_path: Path) -> None:
    s = record(64)
    t_ns = seconds_to_ns(s.t, T0)
    with McapWriter(tmp_path / "batch.mcap") as w:
        w.write_joint_states("/joint_states", t_ns, s.joint_names, s.q, s.qd, s.tau)
    with McapWriter(tmp_path / "inc.mcap", chunk_size=1024) as w:
        for k in range(len(s)):
            w.write_joint_states("/joint_states", t_ns[k:k + 1], s.joint_names, s.q[k:k + 1], s.qd[k:k + 1],
                                 s.tau[k:k + 1])

    def payloads(path: Path) -> list[bytes]:
        with open(path, "rb") as fh:
            return [m.data for _s, _c, m in make_reader(fh).iter_messages()]
    assert payloads(tmp_path / "batch.mcap") == payloads(tmp_path / "inc.mcap")
    assert_same(read_mcap(tmp_path / "batch.mcap"), read_mcap(tmp_path / "inc.mcap"), ref=False)


def test_ground_truth_on_other_stamps_is_interpolated(tmp_path: Path) -> None:
    s = record(101)
    path = tmp_path / "gt.mcap"
    t_ns = seconds_to_ns(s.t, T0)
    slope = np.stack([s.t, -2 * s.t], axis=1)  # linear truth: interpolation is exact
    with McapWriter(path) as w:
        w.write_joint_states("/joint_states", t_ns, s.joint_names, s.q, s.qd, s.tau)
        w.write_joint_states("/ground_truth/tau_ext", t_ns[::2] + 0, s.joint_names[::-1], np.zeros((51, 0)),
                             None, slope[::2, ::-1])
    back = read_mcap(path)
    np.testing.assert_allclose(back.tau_ext_ref, slope, atol=1e-12)
    assert back.meta["read_report"]["reference_interpolated"] == 1


def test_robot_description_and_metadata(tmp_path: Path) -> None:
    s = record(10)
    urdf = '<robot name="two_link"><link name="base"/></robot>'
    path = tmp_path / "desc.mcap"
    with McapWriter(path) as w:
        w.write_string("/robot_description", T0, urdf)
        w.write_samples(s, t0_ns=T0)
        w.add_metadata("run", {"seed": "3"})
    back = open_log(path)
    assert back.meta["robot_description"] == urdf
    assert back.meta["mcap_metadata"] == {"run": {"seed": "3"}}


def test_copy_from_keeps_messages_and_adds_topics(tmp_path: Path) -> None:
    s = record(300)
    src = tmp_path / "src.mcap"
    _ros2_file(src, s)  # channels inside chunks, as the reference writer puts them
    out = tmp_path / "overlay.mcap"
    with McapWriter(out, chunk_size=2048) as w:
        copied = w.copy_from(src)
        w.write_joint_states("/fto/fto/tau_ext", seconds_to_ns(s.t, T0), s.joint_names,
                             np.zeros((len(s), 0)), None, 2 * s.tau)
        w.write_json("/fto/events", T0, {"joint": "joint1", "onset": 0.1}, schema_name="fto_fmi/Event")
    assert copied == {"/joint_states": len(s)}

    def messages(path: Path, topic: str) -> list[tuple[int, bytes]]:
        with open(path, "rb") as fh:
            return [(m.log_time, m.data) for _s, c, m in make_reader(fh).iter_messages(topics=[topic])]
    assert messages(out, "/joint_states") == messages(src, "/joint_states")
    back = read_mcap(out)              # /fto/ topics do not compete with /joint_states
    assert_same(read_mcap(src), back, ref=False)
    with open(out, "rb") as fh:
        est = [d.effort for _s, _c, _m, d in make_reader(fh, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages(topics=["/fto/fto/tau_ext"])]
    np.testing.assert_array_equal(est, 2 * s.tau)


def test_writer_is_atomic(tmp_path: Path) -> None:
    path = tmp_path / "never.mcap"
    with pytest.raises(RuntimeError):
        with McapWriter(path) as w:
            w.write_samples(record(50))
            raise RuntimeError("listener crashed")
    assert list(tmp_path.iterdir()) == []


def test_writer_rejects_negative_times(tmp_path: Path) -> None:
    with McapWriter(tmp_path / "neg.mcap") as w:
        with pytest.raises(Exception, match="negative time"):
            w.write_joint_states("/joint_states", np.array([-5]), ("a",), np.zeros((1, 1)))


def test_big_endian_cdr_parses_like_little_endian() -> None:
    import struct

    def be_message() -> bytes:
        out = bytearray(b"\x00\x00\x00\x00") + struct.pack(">iI", 7, 250)
        out += struct.pack(">I", 1) + b"\0"            # frame_id ""
        while (len(out) - 4) % 4:
            out.append(0)
        out += struct.pack(">I", 1) + struct.pack(">I", 2) + b"a\0"
        for values in ([1.5], [], [-2.25]):
            while (len(out) - 4) % 4:
                out.append(0)
            out += struct.pack(">I", len(values))
            if values:
                while (len(out) - 4) % 8:
                    out.append(0)
                out += struct.pack(f">{len(values)}d", *values)
        return bytes(out)
    msg = parse_joint_state(be_message())
    assert msg.stamp_ns == 7 * 10**9 + 250 and msg.names == ("a",)
    assert msg.position.tolist() == [1.5] and msg.velocity.size == 0 and msg.effort.tolist() == [-2.25]


def test_cut_cdr_message_is_an_error_naming_it() -> None:
    from fto_fmi.logs.cdr import encode_joint_states

    row = encode_joint_states(np.array([0]), ("a", "b"), np.ones((1, 2)), None, np.ones((1, 2)))[0]
    with pytest.raises(LogError, match="here: not a valid CDR"):
        parse_joint_state(row.tobytes()[:-5], "here")


def test_json_events_are_plain_json(tmp_path: Path) -> None:
    path = tmp_path / "ev.mcap"
    event = {"onset": 1.25, "joint": "joint2", "level": "collision", "peak": 4.0}
    with McapWriter(path) as w:
        w.write_json("/fto/events", T0, event, schema_name="fto_fmi/CollisionEvent",
                     json_schema={"type": "object", "properties": {"onset": {"type": "number"}}})
    with open(path, "rb") as fh:
        (schema, channel, message), = list(make_reader(fh).iter_messages())
    assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
    assert json.loads(message.data) == event


@pytest.mark.parametrize("first", [False, True])
def test_copy_from_verbatim_and_rechunked_agree(tmp_path: Path, first: bool) -> None:
    """Copied first, chunks pass through compressed; after another channel, ids shift and chunks are
    rebuilt. Both give the source's messages."""
    s = record(400)
    src = tmp_path / "src.mcap"
    with McapWriter(src, chunk_size=1024) as w:
        w.write_samples(s, t0_ns=T0)
    out = tmp_path / "out.mcap"
    with McapWriter(out) as w:
        if first:
            w.write_string("/note", T0, "registered before the copy")
        assert w.copy_from(src) == {"/joint_states": 400, "/ground_truth/tau_ext": 400}

    def by_topic(path: Path) -> dict[str, list[tuple[int, bytes]]]:
        out: dict[str, list[tuple[int, bytes]]] = {}
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            for _s, c, m in reader.iter_messages(log_time_order=False):
                out.setdefault(c.topic, []).append((m.log_time, m.data))
            stats = reader.get_summary().statistics  # type: ignore[union-attr]
            assert stats.message_count == sum(len(v) for v in out.values())
        return out
    got, want = by_topic(out), by_topic(src)
    assert {k: v for k, v in got.items() if k != "/note"} == want
    assert_same(read_mcap(out), s)


def test_copy_from_a_truncated_input(tmp_path: Path) -> None:
    s = record(600)
    src = tmp_path / "src.mcap"
    with McapWriter(src, chunk_size=1024) as w:
        w.write_samples(s, t0_ns=T0)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 3])
    with pytest.raises(LogError, match="cut.mcap: file ends inside"):
        with McapWriter(tmp_path / "o1.mcap") as w:
            w.copy_from(cut)
    assert not (tmp_path / "o1.mcap").exists()
    with McapWriter(tmp_path / "o2.mcap") as w:
        copied = w.copy_from(cut, allow_truncated=True)
    kept = read_mcap(cut, allow_truncated=True)
    assert copied == {"/joint_states": len(kept)}
    assert_same(read_mcap(tmp_path / "o2.mcap"), kept, ref=False)


def test_a_damaged_message_index_falls_back_to_walking_the_chunk(tmp_path: Path) -> None:
    """Message indexes speed reading up but are not trusted blindly: one pointing into the middle of a
    record is ignored and the chunk's records are walked instead — same samples."""
    import struct

    s = record(200)
    path = tmp_path / "idx.mcap"
    with McapWriter(path, chunk_size=1 << 20, compression="") as w:
        w.write_samples(s, t0_ns=T0)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    ci = summary.chunk_indexes[0]
    first = min(ci.message_index_offsets.values())
    # first entry of that message index: (log_time u64, offset u64) right after opcode, length, id, size
    entry = first + 9 + 2 + 4
    (offset,) = struct.unpack_from("<Q", data, entry + 8)
    struct.pack_into("<Q", data, entry + 8, offset + 40)
    path.write_bytes(bytes(data))
    assert_same(read_mcap(path), s)


def test_an_unreadable_side_topic_does_not_block_the_joint_states(tmp_path: Path) -> None:
    s = record(30)
    path = tmp_path / "side.mcap"
    with McapWriter(path) as w:
        w.write_samples(s, t0_ns=T0)
        sid = w.register_schema(JOINT_STATE, "ros1msg", b"")
        cid = w.register_channel("/old/joint_states", "ros1", sid)
        w.write_message(cid, T0, b"\x00" * 16)
    assert_same(read_mcap(path), s)
    with pytest.raises(LogError, match=r"side.mcap: topic /old/joint_states has sensor_msgs/msg/JointState "
                                       r"\(ros1msg schema, ros1 messages\), which does not read as"):
        read_mcap(path, topic="/old/joint_states")
    with pytest.raises(LogError, match="topic /robot_description has"):
        with McapWriter(tmp_path / "d.mcap") as w:
            w.write_string("/robot_description", T0, "<robot/>")
        read_mcap(tmp_path / "d.mcap", topic="/robot_description")


def test_the_one_joint_state_topic_is_the_default(tmp_path: Path) -> None:
    s = record(40)
    path = tmp_path / "arm.mcap"
    with McapWriter(path) as w:
        w.write_samples(s, topic="/arm/joint_states", t0_ns=T0)
        w.write_joint_states("/fto/gmo/tau_ext", seconds_to_ns(s.t, T0), s.joint_names, np.zeros((40, 0)), None,
                             s.tau)
    back = read_mcap(path)
    assert back.meta["topic"] == "/arm/joint_states"
    assert_same(back, s)


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_a_chunk_that_fails_its_crc_or_size_is_an_error(tmp_path: Path, compression: str) -> None:
    """A byte changed inside a chunk (the reference writer's, with CRCs): uncompressed, the CRC check names
    it; zstd-compressed, a frame that no longer decompresses to the header's size is named as damaged —
    with the reused decompression buffer as without it."""
    from mcap.writer import CompressionType

    s = record(400)
    path = tmp_path / "crc.mcap"
    with open(path, "wb") as fh:
        w = Ros2Writer(fh, chunk_size=4096, compression=CompressionType.NONE if compression == "none"
                       else CompressionType.ZSTD)
        schema = w.register_msgdef(JOINT_STATE, JOINT_STATE_MSGDEF)
        for k, t_ns in enumerate(seconds_to_ns(s.t, T0)):
            sec, nsec = divmod(int(t_ns), 10**9)
            w.write_message("/joint_states", schema, {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "base"}, "name": list(s.joint_names),
                "position": s.q[k].tolist(), "velocity": s.qd[k].tolist(), "effort": s.tau[k].tolist()},
                log_time=int(t_ns))
        w.finish()
    assert read_mcap(path).t.size == 400
    data = bytearray(path.read_bytes())
    if compression == "none":
        at = data.index(s.joint_names[0].encode(), len(data) // 3)  # a joint name inside a later chunk
        data[at] ^= 0x01
        path.write_bytes(bytes(data))
        with pytest.raises(LogError, match="CRC mismatch; the file is damaged"):
            read_mcap(path)
    else:
        import struct

        pos, chunks = 8, []
        while pos + 9 <= len(data):  # the file's records: opcode u8, length u64
            opcode, length = struct.unpack_from("<BQ", data, pos)
            if opcode == 0x06:
                clen = struct.unpack_from("<I", data, pos + 9 + 28)[0]
                chunks.append(pos + 9 + 40 + clen)  # where its compressed records start
            pos += 9 + length
        at = chunks[len(chunks) // 2]
        for k in range(16, 80):  # damage a compressed chunk's data
            data[at + k] ^= 0x5A
        path.write_bytes(bytes(data))
        with pytest.raises(LogError, match="damaged"):
            read_mcap(path)
