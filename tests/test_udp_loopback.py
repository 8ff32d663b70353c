"""The ``udp_loopback`` python-can interface (:mod:`fto_fmi.live.udp_loopback`): in one process and across
processes, on a channel of its own per test (a random group and a free port: no other run's frames).

Every receive loop is bounded by a count and a timeout; no wall-clock time is asserted."""

from __future__ import annotations

import asyncio
import json
import select
import socket
import struct
import subprocess
import sys
import textwrap

import can
import pytest

from fto_fmi.live import udp_loopback as lb
from fto_fmi.live.udp_loopback import FRAME, HEADER, UdpLoopbackBus, parse_channel, unused_channel

TIMEOUT = 5.0


@pytest.fixture
def channel() -> str:
    return unused_channel()


def _bus(channel: str, **kwargs: object) -> can.BusABC:
    return can.Bus(interface="udp_loopback", channel=channel, **kwargs)


def _frames() -> list[can.Message]:
    """Classic, extended, remote, error, FD (BRS, ESI) frames of 0 … 64 data bytes."""
    return [
        can.Message(arbitration_id=0x123, is_extended_id=False, data=[1, 2, 3]),
        can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True, data=bytes(range(8))),
        can.Message(arbitration_id=0x7FF, is_extended_id=False, is_remote_frame=True, dlc=5),
        can.Message(arbitration_id=0x40, is_extended_id=False, is_error_frame=True, data=bytes(8)),
        can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, is_fd=True, bitrate_switch=True,
                    data=bytes(range(64))),
        can.Message(arbitration_id=0x10, is_extended_id=False, is_fd=True, error_state_indicator=True,
                    data=bytes(range(12)), dlc=12),
        can.Message(arbitration_id=0x0, is_extended_id=False, data=b""),
    ]


def _read(bus: can.BusABC, count: int) -> list[can.Message]:
    out = []
    for _ in range(count):
        msg = bus.recv(TIMEOUT)
        assert msg is not None, f"only {len(out)} of {count} frames arrived"
        out.append(msg)
    return out


def test_the_interface_is_registered_with_python_can() -> None:
    assert "udp_loopback" in can.interfaces.VALID_INTERFACES
    with can.Bus(interface="udp_loopback", channel=unused_channel()) as bus:
        assert isinstance(bus, UdpLoopbackBus)
        assert bus.channel_info.startswith("udp_loopback 239.74.")


def test_frames_round_trip_as_on_python_cans_virtual_bus(channel: str) -> None:
    """What another bus on the channel reads equals what python-can's virtual bus delivers (Message.equals:
    id, extended, remote, error, FD, BRS, ESI, DLC, data, direction), timestamps kept."""
    frames = _frames()
    virtual_channel = f"virtual-{channel}"
    with (_bus(channel, preserve_timestamps=True) as tx, _bus(channel) as rx,
          can.Bus(interface="virtual", channel=virtual_channel, preserve_timestamps=True) as vtx,
          can.Bus(interface="virtual", channel=virtual_channel) as vrx):
        for i, msg in enumerate(frames):
            msg.timestamp = 1_700_000_000.25 + i * 1e-3
            tx.send(msg)
            vtx.send(msg)
        got, want = _read(rx, len(frames)), _read(vrx, len(frames))
        assert rx.recv(0.05) is None
    for g, w, sent in zip(got, want, frames, strict=True):
        assert g.equals(w, timestamp_delta=0.0, check_channel=False), (g, w)
        assert g.timestamp == sent.timestamp  # float64 on the wire: exact
        assert g.is_rx and g.channel == tx.channel
        assert g.data == sent.data and g.dlc == sent.dlc


def test_send_many_sends_a_cycle_in_one_datagram_in_order(channel: str) -> None:
    frames = _frames() * 20  # 140 frames: three datagrams of at most MAX_BATCH
    with _bus(channel) as tx, _bus(channel) as rx:
        assert tx.send_many(frames) == len(frames)
        got = _read(rx, len(frames))
        assert rx.recv(0.05) is None
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in frames]
    assert len({m.timestamp for m in got[:lb.MAX_BATCH]}) == 1  # one datagram: one send time


def test_send_stamps_the_send_time_unless_asked_to_keep_the_messages_own(channel: str) -> None:
    import time

    msg = can.Message(arbitration_id=1, is_extended_id=False, data=[1], timestamp=12.5)
    with _bus(channel) as tx, _bus(channel, preserve_timestamps=True) as keep, _bus(channel) as rx:
        before = time.time()
        tx.send(msg)
        stamped = _read(rx, 1)[0].timestamp
        keep.send(msg)
        kept = _read(rx, 1)[0].timestamp
        after = time.time()
    assert before <= stamped <= after
    assert kept == 12.5


def test_own_frames_are_not_read_unless_asked_and_come_back_as_tx(channel: str) -> None:
    msg = can.Message(arbitration_id=0x55, is_extended_id=False, data=[5])
    with _bus(channel) as quiet, _bus(channel, receive_own_messages=True) as echo, _bus(channel) as other:
        quiet.send(msg)
        echo.send(msg)
        assert quiet.recv(0.2).is_rx  # echo's frame; its own is skipped
        assert quiet.recv(0.1) is None
        first, second = _read(echo, 2)
        assert first.is_rx and not second.is_rx  # quiet's frame (rx), then its own (tx)
        assert [m.is_rx for m in _read(other, 2)] == [True, True]
        # a bus that does not read its own frames never gets them queued: the kernel's socket filter drops them
        assert quiet.own_filtered_in_kernel and not echo.own_filtered_in_kernel
        quiet.send(msg)
        assert select.select([quiet.fileno()], [], [], 0.2)[0] == []
        assert _read(other, 1)[0].arbitration_id == 0x55  # (it went out)


def test_several_buses_in_one_process_each_get_every_frame(channel: str) -> None:
    buses = [_bus(channel) for _ in range(4)]
    try:
        for i, bus in enumerate(buses):
            bus.send(can.Message(arbitration_id=0x100 + i, is_extended_id=False, data=[i]))
        for i, bus in enumerate(buses):
            ids = sorted(m.arbitration_id for m in _read(bus, 3))
            assert ids == [0x100 + j for j in range(4) if j != i]
            assert bus.recv(0.05) is None
    finally:
        for bus in buses:
            bus.shutdown()


def test_channels_do_not_meet(channel: str) -> None:
    other = unused_channel()
    with _bus(channel) as a, _bus(other) as b, _bus(channel) as a2:
        b.send(can.Message(arbitration_id=2, is_extended_id=False))
        a2.send(can.Message(arbitration_id=1, is_extended_id=False))
        assert _read(a, 1)[0].arbitration_id == 1
        assert a.recv(0.1) is None


@pytest.mark.parametrize("where", ["constructor", "set_filters"])
def test_filters_standard_and_extended(channel: str, where: str) -> None:
    filters = [{"can_id": 0x120, "can_mask": 0x7F0, "extended": False},
               {"can_id": 0x1ABCDEF0, "can_mask": 0x1FFFFFFF, "extended": True}]
    with _bus(channel) as tx, _bus(channel, can_filters=filters if where == "constructor" else None) as rx:
        if where == "set_filters":
            rx.set_filters(filters)
        tx.send_many(_frames() + [can.Message(arbitration_id=0x12F, is_extended_id=False),
                                  can.Message(arbitration_id=0x123, is_extended_id=True)])
        got = []
        while (msg := rx.recv(0.3)) is not None and len(got) < 10:
            got.append((msg.arbitration_id, msg.is_extended_id))
    assert got == [(0x123, False), (0x1ABCDEF0, True), (0x12F, False)]


def test_filters_set_while_frames_of_a_datagram_wait(channel: str) -> None:
    """set_filters applies to frames already unpacked and not yet read, and a datagram nothing is wanted of
    any more leaves the socket (it is not read again)."""
    with _bus(channel) as tx, _bus(channel) as rx:
        tx.send_many([can.Message(arbitration_id=i, is_extended_id=False) for i in (1, 2, 3)])
        tx.send(can.Message(arbitration_id=4, is_extended_id=False))
        assert _read(rx, 1)[0].arbitration_id == 1
        rx.set_filters([{"can_id": 4, "can_mask": 0x7FF}])
        assert _read(rx, 1)[0].arbitration_id == 4
        assert rx.recv(0.05) is None


def test_a_notifier_on_an_asyncio_loop_reads_every_frame_through_fileno(channel: str) -> None:
    """fileno() stays readable while frames of a datagram wait: the Notifier's add_reader path (one recv(0)
    per readable event) misses none of a 9-frame datagram."""
    frames = [can.Message(arbitration_id=0x101 + i, is_extended_id=False, data=[i]) for i in range(9)]

    async def main() -> list[int]:
        reader = can.AsyncBufferedReader()
        with _bus(channel) as tx, _bus(channel) as rx:
            assert rx.fileno() >= 0
            notifier = can.Notifier(rx, [reader], loop=asyncio.get_running_loop())
            try:
                tx.send_many(frames)
                tx.send_many(frames)
                return [(await asyncio.wait_for(reader.get_message(), TIMEOUT)).arbitration_id for _ in range(18)]
            finally:
                notifier.stop()

    assert asyncio.run(main()) == [m.arbitration_id for m in frames] * 2


def test_a_threaded_notifier_gets_every_frame(channel: str) -> None:
    with _bus(channel) as tx, _bus(channel) as rx:
        reader = can.BufferedReader()
        notifier = can.Notifier(rx, [reader], timeout=0.05)
        try:
            tx.send_many(_frames())
            got = [reader.get_message(TIMEOUT) for _ in range(len(_frames()))]
        finally:
            notifier.stop()
    assert [m.arbitration_id for m in got if m is not None] == [m.arbitration_id for m in _frames()]


def test_recv_times_out_and_a_shut_down_bus_refuses(channel: str) -> None:
    bus = _bus(channel)
    assert bus.recv(0.0) is None
    assert bus.recv(0.05) is None
    bus.shutdown()
    bus.shutdown()  # twice is fine
    with pytest.raises(can.CanOperationError, match="shut down"):
        bus.send(can.Message(arbitration_id=1, is_extended_id=False))
    with pytest.raises(can.CanOperationError):
        bus.recv(0.01)


def test_frames_a_frame_cannot_carry_are_refused(channel: str) -> None:
    with _bus(channel) as bus:
        with pytest.raises(can.CanOperationError, match="9 data bytes in a classic frame"):
            bus.send(can.Message(arbitration_id=1, is_extended_id=False, data=bytes(9)))
        with pytest.raises(can.CanOperationError, match="65 data bytes in an FD frame"):
            bus.send(can.Message(arbitration_id=1, is_extended_id=False, is_fd=True, data=bytes(65)))


@pytest.mark.parametrize(("text", "group", "port"), [
    (None, lb.DEFAULT_GROUP, lb.DEFAULT_PORT), ("", lb.DEFAULT_GROUP, lb.DEFAULT_PORT),
    ("239.1.2.3:5000", "239.1.2.3", 5000), ("239.1.2.3", "239.1.2.3", lb.DEFAULT_PORT),
    ("5001", lb.DEFAULT_GROUP, 5001), (5002, lb.DEFAULT_GROUP, 5002), (" 224.0.1.9:1 ", "224.0.1.9", 1)])
def test_channel_strings(text: object, group: str, port: int) -> None:
    assert parse_channel(text) == (group, port)


@pytest.mark.parametrize(("text", "message"), [
    ("10.0.0.1:5000", "10.0.0.1 in channel '10.0.0.1:5000' is not an IPv4 multicast group"),
    ("239.1.2.3:0", "is not GROUP:PORT, GROUP or PORT"), ("239.1.2.3:70000", "is not GROUP:PORT"),
    ("vcan0", "is not GROUP:PORT"), ("239.1.2:5", "is not GROUP:PORT"), ("[ff02::1]:5", "is not GROUP:PORT")])
def test_bad_channels_are_a_clear_initialization_error(text: str, message: str) -> None:
    with pytest.raises(can.CanInitializationError, match=message.replace("(", r"\(").replace("[", r"\[")):
        can.Bus(interface="udp_loopback", channel=text)


def test_the_socket_stays_on_the_loopback_interface(channel: str) -> None:
    with _bus(channel) as bus:
        sock = bus._sock  # noqa: SLF001 - the options are the point of this test
        assert socket.inet_ntoa(sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, 4)) == "127.0.0.1"
        assert sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
        assert sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP) == 1
        assert bus.rcvbuf >= 2 * 212_992  # raised above the kernel default (doubled by the kernel)


def test_kernel_drops_are_counted_from_the_senders_numbers(channel: str) -> None:
    """A receiver whose buffer overflows loses datagrams; the gaps in the sender's frame numbers count every
    frame lost: frames read + counted = frames sent."""
    frames = [can.Message(arbitration_id=0x100 + i, is_extended_id=False, data=bytes(8)) for i in range(9)]
    with _bus(channel) as tx, _bus(channel, receive_buffer=4096) as rx:
        for _ in range(300):
            tx.send_many(frames)
        got = 0
        while rx.recv(0.2) is not None and got < 10_000:
            got += 1
        tx.send_many(frames)  # a drop is seen at the sender's next datagram that arrives
        while rx.recv(0.2) is not None and got < 10_000:
            got += 1
        assert rx.rx_overflows > 0
        assert got + rx.rx_overflows == 301 * 9


def test_foreign_datagrams_on_the_channel_are_skipped_and_counted(channel: str) -> None:
    group, port = parse_channel(channel)
    with _bus(channel) as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        good = HEADER.pack(b"FL", 1, 1, 0, 7) + FRAME.pack(1.5, 0x42, 0, 1, 1, b"\x09")
        for junk in (b"", b"hello", good[:-1], b"XX" + good[2:], good[:2] + b"\x09" + good[3:],
                     HEADER.pack(b"FL", 1, 1, 0, 7) + FRAME.pack(1.5, 0x42, 0, 1, 65, b"")):
            raw.sendto(junk, (group, port))
        raw.sendto(good, (group, port))
        msg = rx.recv(TIMEOUT)
        assert msg is not None and msg.arbitration_id == 0x42 and bytes(msg.data) == b"\x09"
        assert msg.timestamp == 1.5 and not msg.is_extended_id
        assert rx.malformed == 6


def test_the_wire_format_is_the_documented_one() -> None:
    assert (HEADER.size, FRAME.size) == (16, 80)
    assert struct.calcsize("<2sBBIQ") + lb.MAX_BATCH * FRAME.size < 65_507  # one UDP datagram


_CHILD = textwrap.dedent("""
    import json, sys
    import can
    channel, mode = sys.argv[1], sys.argv[2]
    with can.Bus(interface="udp_loopback", channel=channel) as bus:
        if mode == "echo":  # announce, then send back every frame it reads (+0x100 on the id), 20 frames
            bus.send(can.Message(arbitration_id=0x7EF, is_extended_id=False, data=b"ready"))
            out = []
            for _ in range(20):
                msg = bus.recv(10.0)
                if msg is None:
                    break
                out.append(can.Message(arbitration_id=msg.arbitration_id + 0x100, is_extended_id=msg.is_extended_id,
                                       is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch, data=msg.data))
                if msg.arbitration_id == 0x7FE:
                    break
            bus.send_many(out)
            print(json.dumps({"read": len(out), "overflows": bus.rx_overflows}))
""")


def test_across_processes_frames_go_both_ways(channel: str) -> None:
    """A real second process on the channel: it reads what this one sends (classic, extended, FD) and sends
    it back in one datagram; this process reads none of its own frames."""
    frames = [can.Message(arbitration_id=0x10 + i, is_extended_id=bool(i % 2), is_fd=i % 3 == 0,
                          bitrate_switch=i % 3 == 0, data=bytes(range(i * 4 if i % 3 == 0 else i % 9)))
              for i in range(12)] + [can.Message(arbitration_id=0x7FE, is_extended_id=False)]
    with _bus(channel) as bus:
        child = subprocess.Popen([sys.executable, "-c", _CHILD, channel, "echo"], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        try:
            ready = bus.recv(30.0)
            assert ready is not None and bytes(ready.data) == b"ready", child.stderr.read() if child.stderr else ""
            bus.send_many(frames)
            back = _read(bus, len(frames))
            out, err = child.communicate(timeout=30)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait(10)
    assert child.returncode == 0, err
    assert json.loads(out) == {"read": len(frames), "overflows": 0}
    assert [(m.arbitration_id - 0x100, m.is_extended_id, m.is_fd, bytes(m.data)) for m in back] == \
        [(m.arbitration_id, m.is_extended_id, m.is_fd, bytes(m.data)) for m in frames]
    assert all(m.is_rx for m in back)


def test_own_frames_are_skipped_when_read_where_no_socket_filter_could_be_attached(
        channel: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(UdpLoopbackBus, "_drop_own_in_kernel", lambda self, sock: False)
    with _bus(channel) as quiet, _bus(channel) as other:
        assert not quiet.own_filtered_in_kernel
        quiet.send_many([can.Message(arbitration_id=0x55, is_extended_id=False)] * 3)
        assert select.select([quiet.fileno()], [], [], TIMEOUT)[0]  # its own datagram is queued ...
        assert quiet.recv(0.1) is None  # ... and skipped
        assert select.select([quiet.fileno()], [], [], 0)[0] == []  # (and taken out of the socket)
        other.send(can.Message(arbitration_id=0x56, is_extended_id=False))
        assert _read(quiet, 1)[0].arbitration_id == 0x56
        assert len(_read(other, 3)) == 3


def test_sim_arm_sends_on_it_and_a_python_can_program_reads_every_frame(channel: str) -> None:
    """``fto-fmi sim-arm -i udp_loopback`` (in this process) and a plain python-can bus on the channel: every
    frame of the run arrives, each cycle's frames in one datagram, carrying the arm's sample times."""
    from fto_fmi.cli import main
    from fto_fmi.live.protocol import load_dbc
    from fto_fmi.live.transmitter import scenario_for, scenario_frames

    with _bus(channel) as rx:
        assert main(["sim-arm", "-i", "udp_loopback", "-c", channel, "--scenario", "paper", "--duration", "0.05",
                     "--quiet"]) == 0
        got = []
        while (msg := rx.recv(0.5)) is not None and len(got) < 1000:
            got.append(msg)
        assert rx.rx_overflows == 0
    want = [f for cycle in scenario_frames(load_dbc(), scenario_for("paper", duration=0.05)) for f in cycle]
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in want]
    stamps = [m.timestamp for m in got]
    per_cycle = len(want) // len(set(stamps))
    assert per_cycle == 3 and all(len(set(stamps[i:i + 3])) == 1 for i in range(0, len(stamps), 3))
    gaps = [b - a for a, b in zip(stamps[::3], stamps[3::3], strict=False)]
    assert max(abs(g - 0.001) for g in gaps) < 1e-5  # the sample period, whatever this machine's scheduling


def test_a_bad_channel_is_a_one_line_error_of_the_cli(capsys: pytest.CaptureFixture[str]) -> None:
    from fto_fmi.cli import main

    assert main(["listen", "-i", "udp_loopback", "-c", "10.1.1.1:5", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "10.1.1.1 in channel '10.1.1.1:5' is not an IPv4 multicast group" in err
