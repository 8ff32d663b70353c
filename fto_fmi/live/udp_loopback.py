"""``udp_loopback``: a hub-less CAN bus between processes of one host, as a python-can interface.

Every bus on one channel (``GROUP:PORT``, an IPv4 multicast group and a UDP port) sees every frame the
others send, in any process of this host: ``can.Bus(interface="udp_loopback", channel="239.74.70.1:47001")``,
``fto-fmi listen -i udp_loopback``, ``fto-fmi sim-arm -i udp_loopback``. There is no server: frames go
through the kernel's loopback device as multicast datagrams. They never leave the host — the sender's
multicast interface is 127.0.0.1 (``IP_MULTICAST_IF``), the hop limit 0 (``IP_MULTICAST_TTL``), and the
receiver joins the group on 127.0.0.1 only (``IP_ADD_MEMBERSHIP``). (python-can's own ``udp_multicast``
sends through the default route, i.e. onto the network.)

Channel: ``GROUP:PORT``, ``GROUP`` (port :data:`DEFAULT_PORT`), ``PORT`` (group :data:`DEFAULT_GROUP`),
or empty / None (both defaults). GROUP must be an IPv4 multicast address (224.0.0.0/4; 239.0.0.0/8, the
administratively scoped block, is meant for this).

Wire format (little-endian, :data:`HEADER` + ``count`` × :data:`FRAME`): a 16-byte header — magic ``b"FL"``,
version, frame count, the sender's sequence number of its first frame (u32), the sending bus's random
64-bit id — then ``count`` fixed 80-byte frames: timestamp (float64, s), arbitration id (u32), flags
(extended, remote, error, FD, bit-rate switch, error state indicator), DLC, data length, one pad byte,
64 data bytes. :meth:`UdpLoopbackBus.send` sends one frame per datagram; :meth:`UdpLoopbackBus.send_many`
sends up to :data:`MAX_BATCH` frames in one datagram (one system call; they arrive together).

Python-can semantics: ``recv(timeout)``; a bus does not read its own frames unless
``receive_own_messages=True`` (own frames are told apart by the sender id — dropped in the kernel by a
socket filter where one can be attached, else skipped when read; with the option they come back with
``is_rx=False``); filters (``can_filters`` / ``set_filters``) are applied in the bus before a frame
becomes a :class:`can.Message`; ``fileno()`` is readable exactly while a frame can be read (a datagram stays
in the socket — read with ``MSG_PEEK`` — until its last frame was handed out, so a ``can.Notifier`` on an
asyncio loop misses nothing); frames carry ``time.time()`` at send, or the message's own timestamp with
``preserve_timestamps=True`` (as python-can's ``virtual`` bus), and ``channel`` = the channel string.

Delivery is **not guaranteed** (UDP): when a receiver's socket buffer is full the kernel drops the datagram.
The buffer is raised to ``receive_buffer`` bytes (default :data:`DEFAULT_RCVBUF`; ``SO_RCVBUFFORCE`` when
allowed, else ``SO_RCVBUF`` up to ``net.core.rmem_max``; less than asked is logged as a warning on the
``can.udp_loopback`` logger, the size granted is :attr:`UdpLoopbackBus.rcvbuf`). Drops are counted, not
hidden: every sender numbers its frames, and a gap in a sender's numbers adds the frames missing to
:attr:`UdpLoopbackBus.rx_overflows` (the attribute the listener adds to its own ``rx_overflows`` count, as
for the batched SocketCAN bus). A drop is seen when a later datagram of that sender arrives; frames lost
after a sender's last datagram and before a receiver's first one are not counted. Datagrams that are not
this format are skipped and counted in :attr:`UdpLoopbackBus.malformed`.
"""

from __future__ import annotations

import ctypes
import errno
import ipaddress
import logging
import os
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import can
from can import BusABC, CanInitializationError, CanInterfaceNotImplementedError, CanOperationError, Message
from can.typechecking import AutoDetectedConfig, CanFilters

from .messages import new_message

__all__ = ["DEFAULT_CHANNEL", "DEFAULT_GROUP", "DEFAULT_PORT", "FRAME", "HEADER", "INTERFACE", "MAX_BATCH",
           "UdpLoopbackBus", "parse_channel", "unused_channel"]

#: The python-can interface name (``can.Bus(interface=INTERFACE)``, ``-i udp_loopback``).
INTERFACE = "udp_loopback"
#: Default multicast group and UDP port of a channel that does not name them.
DEFAULT_GROUP, DEFAULT_PORT = "239.74.70.1", 47001
DEFAULT_CHANNEL = f"{DEFAULT_GROUP}:{DEFAULT_PORT}"
#: Receive buffer asked for, bytes (the kernel doubles the value for its bookkeeping): ~14 000 datagrams of
#: a 9-frame cycle (14 s at 1 kHz), ~2 s of single-frame datagrams at 9 000 frames/s.
DEFAULT_RCVBUF = 16 << 20
#: Datagram header: magic, version, frame count, sequence number of the first frame, sender id.
HEADER = struct.Struct("<2sBBIQ")
#: One frame: timestamp (s), arbitration id, flags, DLC, data length, pad, data (64 bytes, zero-filled).
FRAME = struct.Struct("<dIBBBx64s")
#: The fields of :data:`FRAME` before its data (what is packed and unpacked per frame; the data is copied).
_FRAME_HEAD = struct.Struct("<dIBBBx")
_PAD = [bytes(64 - n) for n in range(65)]  # zeros after n data bytes
MAGIC, VERSION = b"FL", 1
#: Most frames in one datagram (:meth:`UdpLoopbackBus.send_many` splits longer lists).
MAX_BATCH = 64
_F_EXTENDED, _F_REMOTE, _F_ERROR, _F_FD, _F_BRS, _F_ESI = 1, 2, 4, 8, 16, 32
_SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
_IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)
_SO_ATTACH_FILTER = getattr(socket, "SO_ATTACH_FILTER", 26)
#: classic BPF: one instruction (code, jump if true, jump if false, constant), a program (length, pointer)
_BPF_INSN, _BPF_PROG = struct.Struct("HBBI"), struct.Struct("HL")
_BPF_LD_LEN, _BPF_LD_WORD, _BPF_JEQ, _BPF_JGE, _BPF_RET = 0x80, 0x20, 0x15, 0x35, 0x06
_UDP_HEADER = 8
_LOOPBACK = "127.0.0.1"
_LOG = logging.getLogger("can.udp_loopback")
_SEQ_MOD = 1 << 32


def unused_channel() -> str:
    """A channel no other bus is likely to be on: a random group in 239.74.0.0/16 and a UDP port that is
    free on 127.0.0.1 right now (for tests and benchmarks that must not meet another run's frames)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((_LOOPBACK, 0))
        port = int(sock.getsockname()[1])
    a, b = os.urandom(2)
    return f"239.74.{a}.{max(1, b)}:{port}"


def parse_channel(channel: object) -> tuple[str, int]:
    """``(group, port)`` of a channel (see the module docstring); CanInitializationError when it is none."""
    if channel is None or channel == "":
        return DEFAULT_GROUP, DEFAULT_PORT
    text = str(channel).strip()
    group, port_text = DEFAULT_GROUP, str(DEFAULT_PORT)
    if ":" in text:
        group, _, port_text = text.rpartition(":")
    elif "." in text:
        group = text
    else:
        port_text = text
    why = (f"{INTERFACE}: channel {channel!r} is not GROUP:PORT, GROUP or PORT (an IPv4 multicast group such "
           f"as {DEFAULT_GROUP} and a UDP port 1 … 65535; default {DEFAULT_CHANNEL})")
    try:
        port = int(port_text)
        address = ipaddress.IPv4Address(group)
    except ValueError:
        raise CanInitializationError(why) from None
    if not 1 <= port <= 65535:
        raise CanInitializationError(why)
    if not address.is_multicast:
        raise CanInitializationError(f"{INTERFACE}: {group} in channel {channel!r} is not an IPv4 multicast group "
                                     f"(224.0.0.0/4; e.g. {DEFAULT_GROUP})")
    return str(address), port


#: flags → (extended, remote, error, FD, bit-rate switch, error state indicator)
_FLAG_BITS = [tuple(bool(f & bit) for bit in (_F_EXTENDED, _F_REMOTE, _F_ERROR, _F_FD, _F_BRS, _F_ESI))
              for f in range(256)]


class UdpLoopbackBus(BusABC):
    """A CAN bus shared by every ``udp_loopback`` bus of this host on one channel (module docstring).

    ``receive_own_messages``: also read the frames this bus sent (``is_rx=False``). ``preserve_timestamps``:
    frames carry the message's timestamp instead of ``time.time()`` at send. ``receive_buffer``: socket
    receive buffer asked for, bytes. ``fd``: the bus is CAN FD (it carries FD frames either way; this sets
    :attr:`protocol`). Other python-can options (``bitrate`` …) are accepted and ignored."""

    def __init__(self, channel: object = None, can_filters: CanFilters | None = None, *,
                 receive_own_messages: bool = False, preserve_timestamps: bool = False,
                 receive_buffer: int = DEFAULT_RCVBUF, fd: bool = False, **kwargs: Any) -> None:
        if not sys.platform.startswith("linux") or not hasattr(socket, "IP_ADD_MEMBERSHIP"):
            raise CanInterfaceNotImplementedError(f"{INTERFACE}: needs Linux IPv4 multicast (IP_ADD_MEMBERSHIP); "
                                                  f"this is {sys.platform}")
        self.group, self.port = parse_channel(channel)
        self.channel = f"{self.group}:{self.port}"
        self.channel_info = f"{INTERFACE} {self.channel} (loopback only)"
        if not (isinstance(receive_buffer, int) and receive_buffer > 0):
            raise CanInitializationError(f"{INTERFACE}: receive_buffer must be a positive number of bytes, "
                                         f"got {receive_buffer!r}")
        self.receive_own_messages = bool(receive_own_messages)
        self.preserve_timestamps = bool(preserve_timestamps)
        self._can_protocol = can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20
        self.sender_id = int.from_bytes(os.urandom(8), "little")
        self.rx_overflows = 0   #: frames other senders sent that never arrived (gaps in their numbers)
        self.malformed = 0      #: datagrams on the channel that were not this format (skipped)
        self.rcvbuf = 0         #: the socket's receive buffer as the kernel set it, bytes
        #: own datagrams are dropped by a socket filter in the kernel (else skipped in Python when read)
        self.own_filtered_in_kernel = False
        self._next_seq: dict[int, int] = {}  # sender id → its next frame number expected
        self._seq = 0
        self._send_lock = threading.Lock()
        self._out = bytearray(HEADER.size + MAX_BATCH * FRAME.size)
        self._in = bytearray(HEADER.size + MAX_BATCH * FRAME.size + 1)  # +1: a longer datagram shows
        self._scratch = bytearray(1)
        self._pending: list[Message] = []  # frames of the datagram at the head of the socket, last first
        self._address = (self.group, self.port)
        self._sock = self._open(receive_buffer)
        self._fd = self._sock.fileno()
        try:
            super().__init__(channel=self.channel, can_filters=can_filters, **kwargs)
        except BaseException:
            self._sock.close()
            raise

    def _open(self, receive_buffer: int) -> socket.socket:
        """The socket: bound to the group and port, joined on 127.0.0.1, sending on 127.0.0.1 with TTL 0."""
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        except OSError as exc:
            raise CanInterfaceNotImplementedError(f"{INTERFACE}: no UDP socket ({exc})") from None
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(self._address)
            loopback = socket.inet_aton(_LOOPBACK)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(self.group) + loopback)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, loopback)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            try:
                sock.setsockopt(socket.IPPROTO_IP, _IP_MULTICAST_ALL, 0)  # only the group joined here
            except OSError:
                pass
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, receive_buffer)
            except OSError:  # not allowed (no CAP_NET_ADMIN): up to net.core.rmem_max
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
            self.rcvbuf = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
            if self.rcvbuf < receive_buffer:
                _LOG.warning("%s: the kernel gave a receive buffer of %d bytes, not the %d asked for (raise "
                             "net.core.rmem_max): a listener that falls behind loses frames sooner", INTERFACE,
                             self.rcvbuf, receive_buffer)
            sock.setblocking(False)
            if not self.receive_own_messages:
                self.own_filtered_in_kernel = self._drop_own_in_kernel(sock)
        except OSError as exc:
            sock.close()
            raise CanInitializationError(f"{INTERFACE}: cannot open channel {self.channel} on the loopback "
                                         f"interface ({exc})", error_code=exc.errno) from None
        return sock

    def _drop_own_in_kernel(self, sock: socket.socket) -> bool:
        """Attach a classic BPF socket filter that drops this bus's own datagrams before they are queued (the
        kernel loops every datagram back to every member, the sender too): a bus that only sends is not woken
        by, and its buffer not filled with, its own frames. Whether it could be attached (else they are
        skipped when read)."""
        sender = self.sender_id.to_bytes(8, "little")
        at = _UDP_HEADER + HEADER.size - 8  # the sender id's offset from the UDP header, where the filter reads
        program = [(_BPF_LD_LEN, 0, 0, 0), (_BPF_JGE, 0, 5, _UDP_HEADER + HEADER.size),  # short: keep (malformed)
                   (_BPF_LD_WORD, 0, 0, at), (_BPF_JEQ, 0, 3, int.from_bytes(sender[:4], "big")),
                   (_BPF_LD_WORD, 0, 0, at + 4), (_BPF_JEQ, 0, 1, int.from_bytes(sender[4:], "big")),
                   (_BPF_RET, 0, 0, 0), (_BPF_RET, 0, 0, 0xFFFFFFFF)]
        code = ctypes.create_string_buffer(b"".join(_BPF_INSN.pack(*insn) for insn in program))
        try:
            sock.setsockopt(socket.SOL_SOCKET, _SO_ATTACH_FILTER,
                            _BPF_PROG.pack(len(program), ctypes.addressof(code)))
        except OSError:
            return False
        return True

    # ------------------------------------------------------------------ send
    def _send_datagram(self, frames: Sequence[Message], timeout: float | None) -> None:
        """One datagram of ``frames`` (1 … MAX_BATCH); CanOperationError (``error_code``) when it cannot go."""
        buf = self._out
        pack = _FRAME_HEAD.pack_into
        head, step = _FRAME_HEAD.size, FRAME.size
        with self._send_lock:
            now = time.time()
            preserve = self.preserve_timestamps
            offset = HEADER.size
            for msg in frames:
                data = msg.data
                size = len(data) if data is not None else 0
                fd = msg.is_fd
                if size > 8 and (size > 64 or not fd):
                    raise CanOperationError(f"{INTERFACE}: {size} data bytes in a{'n FD' if fd else ' classic'} "
                                            f"frame (at most {64 if fd else 8})")
                dlc = msg.dlc
                if not 0 <= dlc <= 255:
                    raise CanOperationError(f"{INTERFACE}: DLC {dlc} outside 0 … 255")
                pack(buf, offset, msg.timestamp if preserve else now, msg.arbitration_id & 0x1FFFFFFF,
                     msg.is_extended_id + 2 * msg.is_remote_frame + 4 * msg.is_error_frame + 8 * fd
                     + 16 * msg.bitrate_switch + 32 * msg.error_state_indicator, dlc, size)
                start = offset + head
                if size:
                    buf[start:start + size] = data
                buf[start + size:offset + step] = _PAD[size]
                offset += step
            HEADER.pack_into(buf, 0, MAGIC, VERSION, len(frames), self._seq, self.sender_id)
            view = memoryview(buf)[:offset]
            deadline = None if timeout is None else time.monotonic() + timeout
            while True:
                try:
                    self._sock.sendto(view, self._address)
                    break
                except OSError as exc:
                    if self._sock.fileno() < 0:
                        raise CanOperationError(f"{INTERFACE}: the bus is shut down") from None
                    left = None if deadline is None else deadline - time.monotonic()
                    if exc.errno != errno.EAGAIN or (left is not None and left <= 0):
                        raise CanOperationError(f"{INTERFACE}: send on {self.channel} failed ({exc})",
                                                error_code=exc.errno) from None
                    select.select([], [self._sock], [], left)  # the send buffer is full: wait for room
            self._seq = (self._seq + len(frames)) % _SEQ_MOD

    def send(self, msg: Message, timeout: float | None = None) -> None:
        """Send one frame (one datagram). ``timeout``: s to wait while the socket's send buffer is full
        (None: until there is room); then a CanOperationError with ``error_code`` EAGAIN."""
        self._send_datagram((msg,), timeout)

    def send_many(self, msgs: Sequence[Message], timeout: float | None = 0.0) -> int:
        """Send ``msgs`` in as few datagrams as :data:`MAX_BATCH` allows (one system call each); the number
        sent. When a later datagram cannot go the count so far is returned; when the first cannot, the
        CanOperationError is raised (``error_code`` EAGAIN: the send buffer is full, try again)."""
        done = 0
        while done < len(msgs):
            batch = msgs[done:done + MAX_BATCH]
            try:
                self._send_datagram(batch, timeout)
            except CanOperationError:
                if done == 0:
                    raise
                return done
            done += len(batch)
        return done

    # --------------------------------------------------------------- receive
    def recv(self, timeout: float | None = None) -> Message | None:
        """The next frame (None after ``timeout`` s). Frames of a datagram already read come without a system
        call, a datagram already waiting without a clock read; only an empty socket is waited on (python-can's
        ``recv`` with its timeout)."""
        if self._pending or self._read_waiting():
            return self._take()
        return super().recv(timeout)

    def _take(self) -> Message:
        pending = self._pending
        msg = pending.pop()
        if not pending:  # the datagram's last frame: take the datagram out of the socket
            self._drop_head()
        return msg

    def _drop_head(self) -> None:
        """Take the datagram at the head of the socket out (its frames are handed out, or none is wanted)."""
        try:
            self._sock.recv_into(self._scratch, 1)
        except OSError:
            pass

    def _read_waiting(self) -> bool:
        """Unpack the datagrams waiting in the socket until one has frames for this bus (True: in
        ``_pending``, the datagram still at the head) or the socket is empty (False); never blocks."""
        sock, buf = self._sock, self._in
        while True:
            try:
                size = sock.recv_into(buf, len(buf), socket.MSG_PEEK)
            except BlockingIOError:
                return False
            except OSError as exc:
                raise CanOperationError(f"{INTERFACE}: receive on {self.channel} failed ({exc})",
                                        error_code=exc.errno) from None
            self._unpack(size)
            if self._pending:
                return True
            self._drop_head()  # nothing in it for this bus (own frames, filtered out, not this format)

    def _recv_internal(self, timeout: float | None) -> tuple[Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if self._pending or self._read_waiting():
                return self._take(), True
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None, True
            try:
                ready = select.select([self._sock], [], [], left)[0]
            except (OSError, ValueError) as exc:
                raise CanOperationError(f"{INTERFACE}: receive on {self.channel} failed ({exc})") from None
            if not ready:
                return None, True

    def _unpack(self, size: int) -> None:
        """The frames of the datagram in ``self._in[:size]`` this bus hands out, into ``_pending`` (last first)."""
        buf = self._in
        if size < HEADER.size:
            self.malformed += 1
            return
        magic, version, count, seq, sender = HEADER.unpack_from(buf)
        if magic != MAGIC or version != VERSION or count < 1 or size != HEADER.size + count * FRAME.size:
            self.malformed += 1
            return
        own = sender == self.sender_id
        if own:
            if not self.receive_own_messages:
                return
        else:
            expected = self._next_seq.get(sender)
            if expected is not None and seq != expected:
                gap = (seq - expected) % _SEQ_MOD
                if gap < _SEQ_MOD // 2:  # (an older number: a duplicate, nothing lost)
                    self.rx_overflows += gap
            self._next_seq[sender] = (seq + count) % _SEQ_MOD
        filters = self._filters
        out = []
        channel = self.channel
        is_rx = not own
        head = _FRAME_HEAD.unpack_from
        step = FRAME.size
        for offset in range(HEADER.size, size, step):
            stamp, can_id, flags, dlc, length = head(buf, offset)
            if length > 64:
                self.malformed += 1
                continue
            if filters is not None and not self._match(can_id, bool(flags & _F_EXTENDED)):
                continue
            start = offset + _FRAME_HEAD.size
            extended, remote, error, fd, brs, esi = _FLAG_BITS[flags]
            out.append(new_message(stamp, can_id, extended, remote, error, channel, dlc, buf[start:start + length],
                                   fd, is_rx, brs, esi))
        out.reverse()
        self._pending = out

    def _match(self, can_id: int, extended: bool) -> bool:
        """python-can's filter rule (``can_id``, ``can_mask``, optional ``extended``) on a raw frame."""
        for flt in self._filters or ():
            if "extended" in flt and flt["extended"] != extended:  # type: ignore[typeddict-item]
                continue
            mask = flt["can_mask"]
            if (can_id ^ flt["can_id"]) & mask == 0:
                return True
        return False

    def _apply_filters(self, filters: CanFilters | None) -> None:
        """Filters are applied in this bus as datagrams are unpacked (``recv`` sees only matching frames);
        frames already unpacked and not yet read are filtered anew."""
        if not self._pending or filters is None:
            return
        self._pending = [m for m in self._pending if self._match(m.arbitration_id, m.is_extended_id)]
        if not self._pending:  # nothing of the datagram at the head of the socket is wanted any more
            self._drop_head()

    def fileno(self) -> int:
        """The socket's descriptor: readable while a frame can be read (see the module docstring)."""
        return self._fd

    def shutdown(self) -> None:
        """Close the socket (leaves the group); the bus cannot be used afterwards."""
        if self._is_shutdown:
            return
        super().shutdown()
        self._pending = []
        self._sock.close()

    @staticmethod
    def _detect_available_configs() -> list[AutoDetectedConfig]:
        return [{"interface": INTERFACE, "channel": DEFAULT_CHANNEL}]
