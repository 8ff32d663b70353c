"""ROS 2 CDR (XCDR1, as rmw/Fast-CDR write it) for the two message types the project reads in bulk:
``sensor_msgs/msg/JointState`` and ``std_msgs/msg/String``.

JointState is decoded in batches with NumPy: every message of one *shape* (same frame id, same joint names,
same array lengths, same byte length) has the same byte layout, so a batch of them is a 2-D ``uint8`` array
whose structural bytes are compared with a template in one operation and whose stamps and ``float64``
arrays are read as strided views. Messages of another shape go through :func:`parse_joint_state` (one
``struct`` walk each). Alignment is relative to the byte after the 4-byte encapsulation header; a
``float64`` sequence aligns to 8 only when it has elements (as mcap-ros2-support and Fast-CDR do).
Times: ``header.stamp`` as int64 nanoseconds (sec · 10⁹ + nanosec).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np

from ..errors import LogError
from .strided import even_runs

JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
CDR_LE = b"\x00\x01\x00\x00"
CDR_BE = b"\x00\x00\x00\x00"

#: The ros2msg definitions a message with a std_msgs/Header embeds after its own (MCAP ros2msg schema).
HEADER_MSGDEFS = """\
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
#: The ros2msg schema text of sensor_msgs/msg/JointState with its dependencies (as ros2 bag writes it).
JOINT_STATE_MSGDEF = """\
std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
""" + HEADER_MSGDEFS
STRING_MSGDEF = "string data\n"

#: The field lines that make a schema "the standard JointState layout" (comments and blanks ignored).
_JOINT_STATE_FIELDS = ("std_msgs/Header header", "string[] name", "float64[] position",
                       "float64[] velocity", "float64[] effort")


def is_standard_joint_state(schema_name: str, schema_text: str) -> bool:
    """True if the schema is sensor_msgs/msg/JointState with the standard fields (fast path applies)."""
    if schema_name not in (JOINT_STATE, "sensor_msgs/JointState"):
        return False
    fields = []
    for line in schema_text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("==="):
            break
        if line:
            fields.append(" ".join(line.split()))
    return tuple(fields) == _JOINT_STATE_FIELDS


def _align(off: int, size: int) -> int:
    rem = (off - 4) % size
    return off + (size - rem if rem else 0)


@dataclass(frozen=True)
class JointStateMessage:
    """One decoded JointState: stamp in ns; arrays in the message's units (rad, rad/s, N·m or A)."""

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    little_endian: bool


@dataclass(frozen=True)
class Layout:
    """Byte layout of one JointState shape."""

    size: int
    little_endian: bool
    frame_id: str
    names: tuple[str, ...]
    counts: tuple[int, int, int]          #: lengths of position, velocity, effort
    offsets: tuple[int, int, int]         #: byte offsets of their first element
    template: bytes                       #: a message of this shape with zero stamp and values
    structural: np.ndarray                #: indices of bytes that must equal the template


def _put_string(out: bytearray, text: str, little: bool) -> None:
    data = text.encode("utf-8") + b"\0"
    while (len(out) - 4) % 4:
        out.append(0)
    out += struct.pack("<I" if little else ">I", len(data)) + data


@lru_cache(maxsize=64)
def layout_for(frame_id: str, names: tuple[str, ...], counts: tuple[int, int, int],
               little_endian: bool = True) -> Layout:
    """The layout (and zero-valued template) of a JointState with these strings and array lengths."""
    u32 = "<I" if little_endian else ">I"
    out = bytearray(CDR_LE if little_endian else CDR_BE)
    out += b"\0" * 8                                  # stamp: sec, nanosec
    _put_string(out, frame_id, little_endian)
    while (len(out) - 4) % 4:
        out.append(0)
    out += struct.pack(u32, len(names))
    for name in names:
        _put_string(out, name, little_endian)
    offsets = []
    value_bytes = np.zeros(0, dtype=np.int64)
    for count in counts:
        while (len(out) - 4) % 4:
            out.append(0)
        out += struct.pack(u32, count)
        if count:
            while (len(out) - 4) % 8:
                out.append(0)
        offsets.append(len(out))
        value_bytes = np.concatenate([value_bytes, np.arange(len(out), len(out) + 8 * count)])
        out += b"\0" * (8 * count)
    free = np.zeros(len(out), dtype=bool)
    free[4:12] = True
    free[value_bytes] = True
    return Layout(len(out), little_endian, frame_id, tuple(names), tuple(counts),  # type: ignore[arg-type]
                  tuple(offsets), bytes(out), np.flatnonzero(~free))  # type: ignore[arg-type]


def parse_joint_state(data: bytes | memoryview, where: str = "") -> JointStateMessage:
    """Decode one CDR JointState (any shape); a malformed message is a :class:`LogError` naming ``where``."""
    buf = bytes(data)
    try:
        if len(buf) < 12 or buf[0] != 0 or buf[1] not in (0, 1):
            raise ValueError("bad CDR encapsulation header")
        little = buf[1] == 1
        end = "<" if little else ">"
        sec, nsec = struct.unpack_from(end + "iI", buf, 4)
        off = 12

        def string(off: int) -> tuple[str, int]:
            off = _align(off, 4)
            (length,) = struct.unpack_from(end + "I", buf, off)
            off += 4
            if off + length > len(buf):
                raise ValueError("string runs past the end")
            text = buf[off:off + max(length - 1, 0)].decode("utf-8")
            return text, off + length

        frame_id, off = string(off)
        off = _align(off, 4)
        (n_names,) = struct.unpack_from(end + "I", buf, off)
        off += 4
        if n_names > len(buf):
            raise ValueError("name count larger than the message")
        names = []
        for _ in range(n_names):
            name, off = string(off)
            names.append(name)
        arrays = []
        for _ in range(3):
            off = _align(off, 4)
            (count,) = struct.unpack_from(end + "I", buf, off)
            off += 4
            if count:
                off = _align(off, 8)
            if off + 8 * count > len(buf):
                raise ValueError("float64 array runs past the end")
            arrays.append(np.frombuffer(buf, dtype=end + "f8", count=count, offset=off).astype(np.float64))
            off += 8 * count
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        raise LogError(f"{where}: not a valid CDR sensor_msgs/msg/JointState ({exc}); "
                       "check the topic's schema") from None
    return JointStateMessage(sec * 1_000_000_000 + nsec, frame_id, tuple(names), arrays[0], arrays[1],
                             arrays[2], little)


def layout_of(msg: JointStateMessage) -> Layout:
    """The layout of a decoded message's shape."""
    counts = (msg.position.size, msg.velocity.size, msg.effort.size)
    return layout_for(msg.frame_id, msg.names, counts, msg.little_endian)


@lru_cache(maxsize=64)
def _runs_cached(structural: bytes) -> tuple[tuple[int, int], ...]:
    idx = np.frombuffer(structural, dtype=np.int64)
    if idx.size == 0:
        return ()
    cuts = np.flatnonzero(np.diff(idx) != 1) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [idx.size]])
    return tuple((int(idx[a]), int(idx[b - 1]) + 1) for a, b in zip(starts, ends, strict=True))


@dataclass(frozen=True)
class _RecordView:
    """One JointState layout as a NumPy structured dtype over a message's bytes (fields need not be
    aligned; records are viewed with any stride): the structural runs as unsigned words of 8, 4, 2 or 1
    bytes (a run's last word may overlap the one before it) compared with the template's, the stamp's
    two words, and each non-empty float64 array as raw bytes (copied as they are, no float work). (A
    fixed-width byte-string field would compare a run in one operation, but NumPy's string comparison
    costs ~40x a word's on equal strings.)"""

    dtype: np.dtype
    checks: tuple[tuple[str, np.generic], ...]  #: (field, template value) of every structural run
    arrays: tuple[str | None, ...]          #: field of position, velocity, effort (None: empty)


@lru_cache(maxsize=64)
def _record_view(template: bytes, structural: bytes, offsets: tuple[int, ...], counts: tuple[int, ...],
                 little_endian: bool) -> _RecordView:
    end = "<" if little_endian else ">"
    names, formats, at = ["sec", "nsec"], [end + "i4", end + "u4"], [4, 8]
    checks: list[tuple[str, np.generic]] = []
    for lo, hi in _runs_cached(structural):
        width = next(w for w in (8, 4, 2, 1) if w <= hi - lo)
        starts = list(range(lo, hi - width + 1, width))
        if starts[-1] + width < hi:
            starts.append(hi - width)  # overlapping the word before it: still every byte compared
        for at_byte in starts:
            fmt, name = f"<u{width}", f"s{at_byte}"
            names.append(name)
            formats.append(fmt)
            at.append(at_byte)
            checks.append((name, np.frombuffer(template, dtype=fmt, count=1, offset=at_byte)[0]))
    arrays: list[str | None] = []
    for k, (off, count) in enumerate(zip(offsets, counts, strict=True)):
        if count:
            names.append(f"a{k}")
            formats.append(f"V{8 * count}")
            at.append(off)
        arrays.append(f"a{k}" if count else None)
    dtype = np.dtype({"names": names, "formats": formats, "offsets": at, "itemsize": len(template)})
    return _RecordView(dtype, tuple(checks), tuple(arrays))


def decode_at(buf: np.ndarray, starts: np.ndarray, layout: Layout,
              runs: list[tuple[int, int, int]] | None | Literal[True] = True,
              out: tuple[np.ndarray, list[np.ndarray]] | None = None
              ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Decode the B messages of ``layout``'s byte length that start at byte ``starts`` [B] (increasing)
    of ``buf`` (uint8).

    Returns (match [B] bool: the message has exactly this shape — every structural byte equals the
    template's, stamps_ns [B] int64, [position, velocity, effort] each [B, count] float64); stamps and
    values are meaningful only where ``match``. Evenly spaced runs of messages (how a recorder writes a
    chunk) are read through one strided structured view each (:class:`_RecordView`): each structural
    word compared with the template's, the stamp words and each array copied straight into the results;
    an irregular layout is gathered into rows first. ``runs``: ``even_runs(starts)`` when the caller has
    it (None: irregular), True to compute it here. ``out``: (stamps [B] int64, [position, velocity,
    effort] each a C-contiguous [B, count] float64) to decode into instead of fresh arrays (returned as
    the stamps and values; rows that do not match hold meaningless bytes).
    """
    starts = np.asarray(starts, dtype=np.int64)
    b = int(starts.size)
    if runs is True:
        runs = even_runs(starts)
    if runs is None:  # irregular: gather rows [B, size] (one copy), then they are one even run
        gathered = np.ascontiguousarray(buf[starts[:, None] + np.arange(layout.size)])
        return decode_at(gathered.reshape(-1), np.arange(b, dtype=np.int64) * layout.size, layout, out=out)
    view = _record_view(layout.template, np.asarray(layout.structural, dtype=np.int64).tobytes(),
                        layout.offsets, layout.counts, layout.little_endian)
    match = np.empty(b, dtype=bool)
    same = np.empty(b, dtype=bool)
    nsec = np.empty(b, dtype=np.int64)
    if out is None:
        sec = np.empty(b, dtype=np.int64)
        values = [np.empty((b, count), dtype=np.float64) for count in layout.counts]
    else:
        sec, values = out[0], list(out[1])
        if sec.shape != (b,) or any(v.shape != (b, c) or not v.flags.c_contiguous
                                    for v, c in zip(values, layout.counts, strict=True)):
            raise ValueError("decode_at: out arrays do not fit the batch and layout")
    raw = [v.view(f"V{8 * v.shape[1]}").reshape(b) if v.shape[1] else None for v in values]
    for first, count, stride in runs:
        rows = slice(first, first + count)
        rec = np.ndarray((count,), dtype=view.dtype, buffer=buf, offset=int(starts[first]), strides=(stride,))
        ok, tmp = match[rows], same[rows]
        for k, (name, value) in enumerate(view.checks):
            np.equal(rec[name], value, out=ok if k == 0 else tmp)
            if k:
                ok &= tmp
        sec[rows] = rec["sec"]
        nsec[rows] = rec["nsec"]
        for dest, field in zip(raw, view.arrays, strict=True):
            if dest is not None and field is not None:  # the 8·count bytes as they are
                dest[rows] = rec[field]
    if not view.checks:
        match[:] = True
    if not layout.little_endian:  # copied as they are: to native byte order
        for v in values:
            v.byteswap(inplace=True)
    sec *= 1_000_000_000
    sec += nsec
    return match, sec, values


def decode_batch(rows: np.ndarray, layout: Layout
                 ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Decode a batch [B, size] uint8 of messages of ``layout``'s byte length (see :func:`decode_at`).

    Returns (match [B] bool: row has exactly this shape, stamps_ns [B] int64, [position, velocity, effort]
    each [B, count] float64); stamps and values are meaningful only where ``match``.
    """
    rows = np.ascontiguousarray(rows, dtype=np.uint8)
    return decode_at(rows.reshape(-1), np.arange(rows.shape[0], dtype=np.int64) * rows.shape[1], layout)


def encode_joint_states(stamps_ns: np.ndarray, names: tuple[str, ...], position: np.ndarray,
                        velocity: np.ndarray | None, effort: np.ndarray | None,
                        frame_id: str = "") -> np.ndarray:
    """Encode B JointStates (little-endian CDR) of one shape → [B, size] uint8, one message per row.

    ``stamps_ns`` [B] int (ns, >= 0); position/velocity/effort [B, n] float64 (velocity or effort may be
    None or have 0 columns: an empty array in the message).
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    b = stamps.shape[0]
    arrays = [np.asarray(a, dtype="<f8").reshape(b, -1) if a is not None else np.zeros((b, 0))
              for a in (position, velocity, effort)]
    counts = tuple(int(a.shape[1]) for a in arrays)
    layout = layout_for(frame_id, tuple(names), counts, True)  # type: ignore[arg-type]
    rows = np.empty((b, layout.size), dtype=np.uint8)
    rows[:] = np.frombuffer(layout.template, dtype=np.uint8)
    sec, nsec = np.divmod(stamps, 1_000_000_000)
    rows[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(b, 4)
    rows[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(b, 4)
    for off, arr in zip(layout.offsets, arrays, strict=True):
        if arr.shape[1]:
            rows[:, off:off + 8 * arr.shape[1]] = np.ascontiguousarray(arr, dtype="<f8").view(np.uint8)
    return rows


def encode_string(text: str) -> bytes:
    """A std_msgs/msg/String in little-endian CDR."""
    data = text.encode("utf-8") + b"\0"
    return CDR_LE + struct.pack("<I", len(data)) + data


def decode_string(data: bytes | memoryview, where: str = "") -> str:
    """The text of a CDR std_msgs/msg/String; malformed → :class:`LogError` naming ``where``."""
    buf = bytes(data)
    try:
        little = buf[1] == 1
        (length,) = struct.unpack_from("<I" if little else ">I", buf, 4)
        if 8 + length > len(buf):
            raise ValueError("string runs past the end")
        return buf[8:8 + max(length - 1, 0)].decode("utf-8")
    except (IndexError, struct.error, ValueError, UnicodeDecodeError) as exc:
        raise LogError(f"{where}: not a valid CDR std_msgs/msg/String ({exc})") from None


#: The ros2msg definition of the overlay's collision events (``/fto/events``), with its dependencies.
COLLISION_EVENT = "fto_fmi/msg/CollisionEvent"
COLLISION_EVENT_MSGDEF = """\
# One collision/contact event of one observer on one joint; times in s on the analysed record's t,
# peak in N·m (N on a prismatic joint); end and duration NaN while the event is on at the record's end.
std_msgs/Header header
string observer
string joint
uint32 joint_index
string level
float64 onset
float64 end
float64 duration
float64 peak
float64 peak_time
""" + HEADER_MSGDEFS


def encode_collision_event(stamp_ns: int, observer: str, joint: str, joint_index: int, level: str,
                           values: tuple[float, float, float, float, float]) -> bytes:
    """A :data:`COLLISION_EVENT` in little-endian CDR; ``values`` = (onset, end, duration, peak,
    peak_time) in s and N·m (NaN for an end not reached)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    out = bytearray(CDR_LE)
    out += struct.pack("<iI", sec, nsec)
    _put_string(out, "", True)
    _put_string(out, observer, True)
    _put_string(out, joint, True)
    while (len(out) - 4) % 4:
        out.append(0)
    out += struct.pack("<I", int(joint_index))
    _put_string(out, level, True)
    while (len(out) - 4) % 8:
        out.append(0)
    out += struct.pack("<5d", *values)
    return bytes(out)
