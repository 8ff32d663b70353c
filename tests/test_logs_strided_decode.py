"""The strided batch decoder (fto_fmi.logs.strided, cdr.decode_at) against the one-by-one decoder.

Messages are encoded by rosbags' CDR serialiser (an independent writer), laid out in a buffer with
MCAP-like record headers in evenly spaced runs, in irregular spacing and big-endian; every message must
decode to what ``parse_joint_state`` says, and a message differing from the layout in any one structural
byte must not match it.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from fto_fmi.logs import cdr
from fto_fmi.logs.strided import RUN_MIN, even_runs, gather

rosbags = pytest.importorskip("rosbags.serde", reason="rosbags is a dev dependency")


@functools.cache
def _typestore():  # noqa: ANN202 - a rosbags Typestore
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _rosbags_joint_state(k: int, names: tuple[str, ...], little: bool = True) -> bytes:
    ts = _typestore()
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    n = len(names)
    rng = np.random.default_rng(k)
    msg = JointState(header=Header(stamp=Time(sec=k, nanosec=1000 * k + 7), frame_id="base"), name=list(names),
                     position=rng.normal(size=n), velocity=rng.normal(size=n), effort=rng.normal(size=n))
    data = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState", little_endian=little))
    return data


def _lay_out(payloads: list[bytes], gaps: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Payloads at increasing offsets with ``gaps[i]`` filler bytes before message i (an MCAP record
    header is 31 bytes): (buffer, payload start offsets)."""
    out, starts = bytearray(), []
    for data, gap in zip(payloads, gaps, strict=True):
        out += bytes([0xAB]) * gap
        starts.append(len(out))
        out += data
    return np.frombuffer(bytes(out), dtype=np.uint8), np.array(starts, dtype=np.int64)


def _check_against_parser(buf: np.ndarray, starts: np.ndarray, payloads: list[bytes]) -> None:
    first = cdr.parse_joint_state(payloads[0])
    layout = cdr.layout_of(first)
    match, stamps, (pos, vel, eff) = cdr.decode_at(buf, starts, layout)
    for i, data in enumerate(payloads):
        msg = cdr.parse_joint_state(data)
        same = msg.names == first.names and len(data) == layout.size
        assert bool(match[i]) == same, i
        if same:
            assert stamps[i] == msg.stamp_ns
            np.testing.assert_array_equal(pos[i], msg.position)
            np.testing.assert_array_equal(vel[i], msg.velocity)
            np.testing.assert_array_equal(eff[i], msg.effort)


@pytest.mark.parametrize("little", [True, False])
def test_even_runs_decode_like_the_parser(little: bool) -> None:
    names = ("joint1", "joint2", "joint3")
    payloads = [_rosbags_joint_state(k, names, little) for k in range(200)]
    # runs of 31-byte headers, then a longer gap (another channel's records) every 40 messages
    gaps = [31 + (57 if k % 40 == 0 else 0) for k in range(200)]
    buf, starts = _lay_out(payloads, gaps)
    runs = even_runs(starts)
    assert runs is not None and len(runs) <= 10
    _check_against_parser(buf, starts, payloads)


def test_irregular_spacing_is_gathered_and_decodes_alike() -> None:
    names = ("a", "b")
    payloads = [_rosbags_joint_state(k, names) for k in range(64)]
    gaps = [31 + (k * 7) % 13 for k in range(64)]
    buf, starts = _lay_out(payloads, gaps)
    assert even_runs(starts) is None  # more than 1 in RUN_MIN changes of spacing
    _check_against_parser(buf, starts, payloads)


def test_a_message_of_another_shape_but_the_same_length_does_not_match() -> None:
    payloads = [_rosbags_joint_state(k, ("joint1", "joint2")) for k in range(50)]
    other = _rosbags_joint_state(99, ("joint1", "jOint2"))  # same length, one name byte differs
    assert len(other) == len(payloads[0])
    for k in (0, 17, 49):
        payloads[k] = other
    buf, starts = _lay_out(payloads, [31] * 50)
    layout = cdr.layout_of(cdr.parse_joint_state(payloads[1]))
    match, _st, _v = cdr.decode_at(buf, starts, layout)
    assert np.flatnonzero(~match).tolist() == [0, 17, 49]
    # every single structural byte is compared: flip each one in turn in message 5
    base = bytearray(buf.tobytes())
    for byte in layout.structural.tolist():
        damaged = bytearray(base)
        damaged[int(starts[5]) + byte] ^= 0x01
        m, _s, _v = cdr.decode_at(np.frombuffer(bytes(damaged), dtype=np.uint8), starts, layout)
        assert not m[5] and m[6], byte


def test_even_runs_cover_every_index_once() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        steps = rng.choice([5, 5, 5, 5, 9, 12], size=n - 1) if n > 1 else np.zeros(0, dtype=int)
        starts = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
        runs = even_runs(starts)
        if runs is None:
            assert np.count_nonzero(np.diff(np.diff(starts))) > n // RUN_MIN
            continue
        covered = []
        for first, count, stride in runs:
            covered += list(range(first, first + count))
            np.testing.assert_array_equal(starts[first:first + count], starts[first] + stride * np.arange(count))
        assert covered == list(range(n))


def test_gather_reads_unaligned_words() -> None:
    raw = np.frombuffer(bytes(range(256)) * 4, dtype=np.uint8)
    for starts in (np.arange(3, 900, 11), np.array([1, 2, 50, 51, 300, 777])):
        got = gather(raw, starts, 2, "<u4")
        want = [int.from_bytes(raw[s + 2:s + 6].tobytes(), "little") for s in starts.tolist()]
        assert got.tolist() == want
        assert gather(raw, starts, 0, ">u2").tolist() == [int.from_bytes(raw[s:s + 2].tobytes(), "big")
                                                          for s in starts.tolist()]


def test_chunk_crc_is_zlibs_crc32() -> None:
    """The chunk CRC the scanner checks is the CRC-32 MCAP specifies (zlib's), on bytes and on views."""
    import os
    import zlib

    from fto_fmi.logs.mcap_scan import crc32

    data = bytearray(os.urandom(200_003))
    for view in (bytes(data), memoryview(data)[7:150_001], b""):
        assert crc32(view) == zlib.crc32(view)


def _write_joint_states(path, n: int, row) -> None:  # noqa: ANN001
    """``n`` JointState messages at 1 kHz through mcap-ros2-support's writer (an independent CDR encoder),
    8 KiB chunks; ``row(k)`` gives message k's names, positions and velocities; efforts (0.5, sin(k/50))."""
    from mcap_ros2.writer import Writer as Ros2Writer

    from fto_fmi.logs.cdr import JOINT_STATE, JOINT_STATE_MSGDEF

    with open(path, "wb") as fh:
        w = Ros2Writer(fh, chunk_size=8192)
        schema = w.register_msgdef(JOINT_STATE, JOINT_STATE_MSGDEF)
        for k in range(n):
            t_ns = 1_000_000_000 + k * 1_000_000
            names, position, velocity = row(k)
            w.write_message("/joint_states", schema, {
                "header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": ""},
                "name": names, "position": position, "velocity": velocity,
                "effort": [0.5, np.sin(k / 50.0)]}, log_time=t_ns)
        w.finish()


def test_summary_counts_size_the_arrays_and_a_wrong_summary_changes_nothing(tmp_path) -> None:  # noqa: ANN001
    """The reader reserves the messages the MCAP summary announces (the reference writer's statistics);
    a summary announcing fewer messages than the file holds (edited) gives the same samples."""
    import struct

    from fto_fmi.logs import read_mcap
    from fto_fmi.logs.mcap_scan import McapScanner, MessageCounts

    path = tmp_path / "counts.mcap"
    n = 3000
    _write_joint_states(path, n, lambda k: (["a", "b"], [0.001 * k, 0.0], [1.0, 0.0]))
    first = next(iter(McapScanner(path, counts=True)))
    assert isinstance(first, MessageCounts) and sorted(first.by_channel.values()) == [n]
    good = read_mcap(path)
    data = bytearray(path.read_bytes())
    at = data.index(struct.pack("<HQ", next(iter(first.by_channel)), n))  # the channel's count in Statistics
    data[at + 2:at + 10] = struct.pack("<Q", 100)
    (tmp_path / "fewer.mcap").write_bytes(bytes(data))
    assert next(iter(McapScanner(tmp_path / "fewer.mcap", counts=True))).by_channel  # the edited hint is read
    fewer = read_mcap(tmp_path / "fewer.mcap")
    for name in ("t", "q", "qd", "tau"):
        np.testing.assert_array_equal(getattr(fewer, name), getattr(good, name))
    assert good.t.size == n


def test_a_later_chunk_of_another_shape_decodes_by_name(tmp_path) -> None:  # noqa: ANN001
    """Batches decode straight into the rows the summary reserves; a later chunk whose messages have the
    same byte length but other joint names (a → b renamed c) does not match the first layout there, falls
    back to the one-by-one decoder and its own layout, and every message still gives its values by name
    (written by mcap-ros2-support's writer, an independent CDR encoder)."""

    from fto_fmi.errors import LogError
    from fto_fmi.logs import read_mcap

    path = tmp_path / "renamed.mcap"
    n, switch = 3000, 2100
    _write_joint_states(path, n, lambda k: (["a", "b" if k < switch else "c"], [0.001 * k, -0.002 * k],
                                            [1.0, 2.0]))
    s = read_mcap(path, joints=["a"])
    assert s.t.size == n
    np.testing.assert_array_equal(s.q[:, 0], 0.001 * np.arange(n))
    np.testing.assert_array_equal(s.qd[:, 0], np.ones(n))
    with pytest.raises(LogError, match=r"joint names change at message 2100: \['a', 'b'\] -> \['a', 'c'\]"):
        read_mcap(path)
