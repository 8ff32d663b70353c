"""JointState topics of a ROS 2 record (MCAP files, rosbag2 folders and ``.db3``) → :class:`JointSamples`.

The storages yield the same items — ``mcap.records`` Schema, Channel and Metadata, and
:class:`~fto_fmi.logs.mcap_scan.MessageBatch` — one *part* (file) after another (channel ids are local to a
part; a split bag's parts are one record). :func:`read_joint_states` collects them:

- **topic**: ``topic``, else ``/joint_states`` if present, else the one JointState topic (topics under
  ``/fto/`` and the ground-truth topic do not count);
- **decoding**: standard ``sensor_msgs/msg/JointState`` in CDR through the NumPy batch decoder
  (:mod:`fto_fmi.logs.cdr`: every message shape seen gets a layout, batches of one shape decode at once);
  other ROS 2 types with ``header``, ``name``, ``position``, ``effort`` fields through mcap-ros2-support
  (``ros2msg``) or rosbags (``ros2idl`` schemas, types known only by name); JSON channels with those
  fields; zstd-compressed messages (rosbag2 ``--compression-mode message``) are decompressed first;
- **joints by name, per message**: the selected joints (``joints``, else the name set of most messages)
  are taken by name from every message that carries them all; messages that carry none of them (a
  gripper's JointState on the same topic) are skipped and counted (``messages_without_joints``); a message
  carrying only some of them is an error naming it. Without ``joints``, a joint whose position, velocity
  or effort is NaN/Inf in *every* message (ros2_control's value for a missing interface) is left out and
  counted (``joints_not_finite``); values of joints not selected are never looked at;
- **clock**: ``header.stamp`` or log time by :mod:`fto_fmi.logs.clock`; both are kept per sample
  (``meta["clock"]``) so outputs can be written on the input's log time and stamps;
- ground truth: JointState on ``/ground_truth/tau_ext`` (effort = τ_d, N·m), matched by joint name;
  ``/robot_description`` (``std_msgs/msg/String``) → ``meta["robot_description"]``; metadata records →
  ``meta["mcap_metadata"]``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Metadata, Schema

from ..errors import LogError
from ..samples import JointSamples, all_finite
from . import cdr
from .assemble import T0_KEY, finish_samples, relative_seconds
from .clock import Clock, check_clock, choose_clock
from .json_guard import load_json
from .mcap_scan import MESSAGE_HEADER, McapScanner, MessageBatch, MessageCounts
from .report import ReadReport
from .strided import gather

JOINT_STATES_TOPIC = "/joint_states"
GROUND_TRUTH_TOPIC = "/ground_truth/tau_ext"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
ESTIMATE_PREFIX = "/fto/"
#: ROS 2 builtin_interfaces/Time: int32 seconds, uint32 nanoseconds.
SEC_RANGE = (-(1 << 31), 1 << 31)
NSEC_RANGE = (0, 1 << 32)
#: Message shapes (joint names, array lengths) given a NumPy layout; more shapes decode one by one.
MAX_LAYOUTS = 64
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
ZSTD_WORD = int.from_bytes(ZSTD_MAGIC, "big")


#: Parts of a record: (name for messages, a function giving its items in file order). The function is
#: handed the set of channel ids the reader keeps, filled as the reader meets their Channel items, so a
#: storage that can select (sqlite3) reads the messages of those channels only.
Part = tuple[str, Callable[[set[int]], Iterable[Schema | Channel | Metadata | MessageBatch | object]]]


def schema_fields(schema_text: str) -> set[str]:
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


def decompress_messages(batch: MessageBatch, where: str, report: ReadReport) -> MessageBatch:
    """The batch with zstd-framed payloads (rosbag2 message compression) decompressed; CDR payloads start
    with 0x00, a zstd frame with 28 B5 2F FD, so the two cannot be confused."""
    if len(batch) == 0:
        return batch
    long_enough = batch.sizes >= 4
    if not long_enough.any():
        return batch
    # the first 4 payload bytes of every message as one big-endian word (a message too short: 0)
    every = bool(long_enough.all())
    heads = gather(batch.buf, batch.offsets if every else batch.offsets[long_enough], MESSAGE_HEADER, ">u4",
                   batch.runs() if every else True)
    packed = np.zeros(len(batch), dtype=bool)
    packed[long_enough] = heads == ZSTD_WORD
    if not packed.any():
        return batch
    import zstandard

    dec = zstandard.ZstdDecompressor()
    pad = b"\0" * 31
    pieces: list[bytes] = []
    sizes = np.empty(len(batch), dtype=np.int64)
    for i in range(len(batch)):
        data = batch.payload(i)
        if packed[i]:
            try:
                data = dec.decompress(data, max_output_size=1 << 26)
            except zstandard.ZstdError as exc:
                raise LogError(f"{where}: message does not decompress (zstd: {exc}); the bag is damaged"
                               ) from None
        pieces += (pad, data)
        sizes[i] = len(data)
    report.count("messages_decompressed", int(packed.sum()))
    offsets = np.concatenate([[0], np.cumsum(sizes + 31)[:-1]]).astype(np.int64)
    return MessageBatch(np.frombuffer(b"".join(pieces), dtype=np.uint8), offsets, batch.channel_ids,
                        batch.log_times, sizes, batch.file_offset)


def _bounded_int(value: Any, bounds: tuple[int, int], what: str) -> int:
    """An integer field within ``bounds`` (an integral float is accepted); else ValueError."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{what} is {type(value).__name__}, not a number")
    if isinstance(value, (float, np.floating)):
        if not np.isfinite(value) or value != int(value):
            raise ValueError(f"{what} = {value!r} is not an integer")
    if not bounds[0] <= value < bounds[1]:
        raise ValueError(f"{what} = {value:.6g} is out of range [{bounds[0]}, {bounds[1]})")
    return int(value)


def _float_array(value: Any, what: str) -> np.ndarray:
    try:
        return np.asarray([] if value is None else value, dtype=np.float64).reshape(-1)
    except OverflowError:
        raise ValueError(f"{what} holds a number too large for float64") from None


@dataclass
class _Group:
    """Messages of one shape (joint names, array lengths): message index, times and values."""

    names: tuple[str, ...]
    counts: tuple[int, int, int]
    first: int
    parts: list[tuple[np.ndarray, ...]]
    #: rows reserved for this shape (the file's summary says how many messages come): batches are then
    #: copied into one set of arrays as they come, not kept and concatenated at the end
    reserve: int = 0
    _columns: tuple[np.ndarray, ...] | None = None
    _rows: int = 0
    #: the message indexes stored so far strictly increase (each part's, and each part after the one before)
    ascending: bool = True
    _last: int = -1  #: the last message index stored (while ``ascending``)

    def _note_order(self, index: np.ndarray, known_ascending: bool = False) -> None:
        """Keep :attr:`ascending` up to date for a part of message indexes ``index`` [m] appended now
        (``known_ascending``: the caller wrote them as consecutive integers)."""
        if not self.ascending or index.size == 0:
            return
        self.ascending = int(index[0]) > self._last and (
            known_ascending or index.size == 1 or bool((index[1:] > index[:-1]).all()))
        self._last = int(index[-1])

    def add(self, arrays: tuple[np.ndarray, ...]) -> None:
        """Append one part (index, stamps, log times, position, velocity, effort) of m messages."""
        m = int(arrays[0].shape[0])
        self._note_order(arrays[0])
        if self._columns is None and not self.parts and self.reserve >= m:
            try:  # (address space only: pages are touched as rows are written)
                self._columns = tuple(np.empty((self.reserve, *a.shape[1:]), dtype=a.dtype) for a in arrays)
            except MemoryError:  # a summary announcing more than the machine can map: no reservation
                self.reserve = 0
        cols = self._columns
        if cols is not None and self._rows + m <= cols[0].shape[0] and all(
                c.dtype == a.dtype and c.shape[1:] == a.shape[1:] for c, a in zip(cols, arrays, strict=True)):
            for c, a in zip(cols, arrays, strict=True):
                c[self._rows:self._rows + m] = a
            self._rows += m
            self.parts = [tuple(c[:self._rows] for c in cols)]
            return
        self._columns = None  # more than reserved: the rest as parts (the reserved rows stay the first)
        self.parts.append(arrays)

    def room(self, m: int) -> tuple[np.ndarray, ...] | None:
        """The next m reserved rows of (index, stamps, log times, position, velocity, effort) to decode
        into, then :meth:`commit` them; None when the reservation does not hold them."""
        cols = self._columns
        if cols is None or self._rows + m > cols[0].shape[0]:
            return None
        return tuple(c[self._rows:self._rows + m] for c in cols)

    def commit(self, m: int, consecutive: bool = False) -> None:
        """The first m rows of the last :meth:`room` hold messages now (in the order they came;
        ``consecutive``: their message indexes are consecutive integers)."""
        cols = self._columns
        assert cols is not None and self._rows + m <= cols[0].shape[0]
        self._note_order(cols[0][self._rows:self._rows + m], consecutive)
        self._rows += m
        self.parts = [tuple(c[:self._rows] for c in cols)]

    def arrays(self) -> tuple[np.ndarray, ...]:
        """(message index, stamp ns, log time ns, position, velocity, effort), in the order added (file
        order, except where one batch held this shape in two byte layouts: the caller sorts by index)."""
        if len(self.parts) == 1:
            return self.parts[0]
        out = tuple(np.concatenate([p[i] for p in self.parts]) for i in range(6))
        self.parts = [out]
        self._columns = None
        return out


class JointStateCollector:
    """Accumulates one JointState-like topic, message shape by message shape."""

    def __init__(self, where: str, topic: str, kind: str, schema: Schema | None, truth: bool = False) -> None:
        self.where = f"{where}: topic {topic}"
        self.topic = topic
        self.truth = truth  #: ground truth: effort only, position may be empty
        self.kind = kind
        self.schema_name = schema.name if schema is not None else ""
        self.seen = 0
        #: messages the file's summary announces for this topic (a sizing hint; 0: unknown)
        self.expected = 0
        self.groups: dict[tuple[tuple[str, ...], tuple[int, int, int]], _Group] = {}
        self.layouts: dict[int, list[cdr.Layout]] = {}
        self._decoder: Callable[[bytes], Any] | None = None
        if kind == "generic":
            from mcap_ros2.decoder import DecoderFactory
            assert schema is not None
            try:
                self._decoder = DecoderFactory().decoder_for("cdr", schema)
            except Exception as exc:  # noqa: BLE001 - mcap_ros2 raises various parse errors
                raise LogError(f"{self.where}: cannot parse schema {schema.name} ({exc})") from None
        elif kind == "rosbags":
            from .rosbag2_types import rosbags_decoder
            assert schema is not None
            self._decoder = rosbags_decoder(schema, self.where)

    @property
    def names(self) -> tuple[str, ...] | None:
        """The default selection: the joint names of the message shape with the most joints (an arm's,
        not its gripper's); None before the first message. Two different name sets of that size (joints
        renamed mid-record) are a LogError: which one is meant only the user knows."""
        if not self.groups:
            return None
        groups = sorted(self.groups.values(), key=lambda g: g.first)
        widest = max(len(g.names) for g in groups)
        top = [g for g in groups if len(g.names) == widest]
        other = next((g for g in top if set(g.names) != set(top[0].names)), None)
        if other is not None:
            raise LogError(f"{self.where}: joint names change at message {other.first}: {list(top[0].names)} -> "
                           f"{list(other.names)}; choose the joints with --joints, crop the log or record one "
                           "arm per topic")
        return top[0].names

    # ---------------------------------------------------------------- one message
    def _from_fields(self, get: Callable[..., Any], k: int) -> cdr.JointStateMessage:
        try:
            stamp_node = get(get(None, "header"), "stamp")
            nanosec = get(stamp_node, "nanosec", True)
            if nanosec is None:  # ROS 1 style JSON
                nanosec = get(stamp_node, "nsec")
            sec = _bounded_int(get(stamp_node, "sec"), SEC_RANGE, "header.stamp.sec")
            nsec = _bounded_int(nanosec, NSEC_RANGE, "header.stamp.nanosec")
            raw_names = get(None, "name")
            if isinstance(raw_names, str | bytes):
                raise TypeError("name is a string, not a list of joint names")
            names = tuple(str(x) for x in raw_names)
            values = [_float_array(get(None, key, key == "velocity"), key)
                      for key in ("position", "velocity", "effort")]
        except (KeyError, AttributeError, TypeError, ValueError, OverflowError) as exc:
            raise LogError(f"{self.where}: message {k} is not a JointState ({type(exc).__name__}: {exc}); "
                           "choose the joint-state topic") from None
        return cdr.JointStateMessage(sec * 1_000_000_000 + nsec, "", names, values[0], values[1], values[2],
                                     True)

    def _decode_one(self, data: bytes, k: int) -> cdr.JointStateMessage:
        if self.kind == "fast":
            return cdr.parse_joint_state(data, f"{self.where} message {k}")
        if self.kind == "json":
            obj = load_json(data, f"{self.where}: message {k}")

            def get(node: Any, key: str, optional: bool = False) -> Any:
                node = obj if node is None else node
                if not isinstance(node, dict):
                    raise TypeError(f"expected an object for {key!r}")
                return node.get(key) if optional else node[key]
            return self._from_fields(get, k)
        assert self._decoder is not None
        try:
            decoded = self._decoder(data)
        except Exception as exc:  # noqa: BLE001 - the decoders raise struct/index errors on bad data
            raise LogError(f"{self.where}: message {k} does not decode as {self.schema_name} ({exc})") from None

        def get_attr(node: Any, key: str, optional: bool = False) -> Any:
            node = decoded if node is None else node
            return getattr(node, key, None) if optional else getattr(node, key)
        return self._from_fields(get_attr, k)

    def _store(self, names: tuple[str, ...], counts: tuple[int, int, int], index: np.ndarray, stamps: np.ndarray,
               log_times: np.ndarray, pos: np.ndarray, vel: np.ndarray, eff: np.ndarray) -> None:
        key = (names, counts)
        group = self.groups.get(key)
        if group is None:
            reserve = self.expected - self.seen if not self.groups else 0  # the first shape: most messages
            group = self.groups[key] = _Group(names, counts, int(index.min()), [], max(reserve, 0))
        group.first = min(group.first, int(index.min()))
        group.add((index, stamps, log_times, pos, vel, eff))

    # ---------------------------------------------------------------- batches
    def add(self, batch: MessageBatch, report: ReadReport) -> None:
        """Decode one batch of this topic's messages."""
        b = len(batch)
        if b == 0:
            return
        k0 = self.seen
        todo = np.ones(b, dtype=bool)
        parts: list[tuple[tuple[str, ...], tuple[int, int, int], tuple[np.ndarray, ...]]] = []
        if self.kind == "fast" and self.layouts:
            # a message a layout matches starts with the CDR header, not a zstd frame: only the others can
            # need decompressing (decompress_messages keeps every message at its index)
            self._fast_all(batch, todo, k0, parts)
            if todo.any():
                unpacked = decompress_messages(batch, self.where, report)
                if unpacked is not batch:
                    batch = unpacked
                    self._fast_all(batch, todo, k0, parts)
        else:
            batch = decompress_messages(batch, self.where, report)
        slow: dict[tuple[tuple[str, ...], tuple[int, int, int]], list[tuple[int, cdr.JointStateMessage]]] = {}
        for i in np.flatnonzero(todo).tolist():
            if not todo[i]:
                continue  # decoded meanwhile by a layout learnt from an earlier message of this batch
            msg = self._decode_one(batch.payload(i), k0 + i)
            counts = (msg.position.size, msg.velocity.size, msg.effort.size)
            slow.setdefault((msg.names, counts), []).append((i, msg))
            todo[i] = False
            if self.kind == "fast" and sum(len(v) for v in self.layouts.values()) < MAX_LAYOUTS:
                layout = cdr.layout_of(msg)
                known = self.layouts.setdefault(layout.size, [])
                if layout not in known:
                    known.append(layout)
                    self._fast(batch, todo, layout, k0, parts)
        for (names, counts), msgs in slow.items():  # one part per shape and batch, not per message
            rows = np.array([i for i, _m in msgs])
            parts.append((names, counts, (
                rows + k0, np.array([m.stamp_ns for _i, m in msgs], dtype=np.int64),
                batch.log_times[rows].astype(np.int64),
                *(np.stack([getattr(m, f) for _i, m in msgs]).reshape(len(msgs), c)
                  for f, c in zip(("position", "velocity", "effort"), counts, strict=True)))))
        # stored in message order (a message decoded one by one before the layout learnt from it decoded
        # the rest of its batch comes first), so a record of one shape needs no sorting at the end
        for names, counts, arrays in sorted(parts, key=lambda p: int(p[2][0][0])):
            self._store(names, counts, *arrays)
        self.seen += b

    def _fast_all(self, batch: MessageBatch, todo: np.ndarray, k0: int,
                  parts: list[tuple[tuple[str, ...], tuple[int, int, int], tuple[np.ndarray, ...]]]) -> None:
        """Decode the messages still ``todo`` with every layout known for their byte length."""
        if todo.all():
            lo, hi = batch.size_range()
            sizes = batch.sizes
        else:
            sizes = batch.sizes[todo]
            lo, hi = int(sizes.min()), int(sizes.max())
        for size in ([lo] if lo == hi else np.unique(sizes).tolist()):
            for layout in self.layouts.get(int(size), []):
                self._fast(batch, todo, layout, k0, parts)

    def _fast(self, batch: MessageBatch, todo: np.ndarray, layout: cdr.Layout, k0: int,
              parts: list[tuple[tuple[str, ...], tuple[int, int, int], tuple[np.ndarray, ...]]]) -> None:
        b = len(batch)
        if not parts and todo.all() and batch.size_range() == (layout.size, layout.size):
            group = self.groups.get((layout.names, layout.counts))
            room = group.room(b) if group is not None else None
            if room is not None and self._fast_into(batch, todo, layout, k0, group, room):  # type: ignore[arg-type]
                return
        idx = np.flatnonzero(todo & (batch.sizes == layout.size))
        if idx.size == 0:
            return
        every = idx.size == b
        ahead = _decoded_ahead(batch, layout) if every else None
        if ahead is not None:
            match, st, (p, v, e) = ahead
        else:
            match, st, (p, v, e) = cdr.decode_at(batch.buf, batch.offsets[idx] + MESSAGE_HEADER, layout,
                                                 batch.runs() if every else True)
        if match.all():
            good = idx
        elif match.any():
            good = idx[match]
            st, p, v, e = st[match], p[match], v[match], e[match]
        else:
            return
        parts.append((layout.names, layout.counts, (good + k0, st, batch.log_times[good].astype(np.int64),
                                                     p, v, e)))
        todo[good] = False

    def _fast_into(self, batch: MessageBatch, todo: np.ndarray, layout: cdr.Layout, k0: int, group: _Group,
                   room: tuple[np.ndarray, ...]) -> bool:
        """Decode a whole batch of one byte length straight into its shape's reserved rows (no copy of the
        decoded arrays), in message order; True when every message matched ``layout`` (else nothing is
        kept and the caller decodes as usual)."""
        index, stamps, log_times, p, v, e = room
        ahead = _decoded_ahead(batch, layout)
        if ahead is not None:  # decoded by a scanner's worker: copied in if it all matched
            match, st, values = ahead
            if not match.all():
                return False
            stamps[:] = st
            for dest, src in zip((p, v, e), values, strict=True):
                dest[:] = src
        else:
            match, _st, _values = cdr.decode_at(batch.buf, batch.offsets + MESSAGE_HEADER, layout, batch.runs(),
                                                out=(stamps, [p, v, e]))
        if not match.all():
            return False  # (the reserved rows are overwritten by the next batch)
        np.add(np.arange(len(batch), dtype=np.int64), k0, out=index)
        log_times[:] = batch.log_times
        group.commit(len(batch), consecutive=True)
        group.first = min(group.first, k0)
        todo[:] = False
        return True

    # ---------------------------------------------------------------- the record
    def select(self, joints: Sequence[str] | None, report: ReadReport, drop_nonfinite: bool = True,
               log_time_order: bool = False
               ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """(joint names, stamps ns, log times ns, position, velocity or None, effort) of the messages that
        carry the joints, in file order (``log_time_order``: stably sorted by log time, as rosbag2 reads a
        ``.db3``); rules in the module docstring."""
        if not self.groups:
            raise LogError(f"{self.where}: no messages")
        chosen = tuple(joints) if joints is not None else self.names
        assert chosen is not None
        if len(set(chosen)) != len(chosen) or not chosen:
            raise LogError(f"{self.where}: joints {list(chosen)}: need distinct joint names")
        pieces = []
        skipped = 0
        first_skipped = None
        for group in sorted(self.groups.values(), key=lambda g: g.first):
            present = [nm for nm in chosen if nm in group.names]
            n_msgs = sum(p[0].size for p in group.parts)
            if not present:
                skipped += n_msgs
                first_skipped = group.first if first_skipped is None else min(first_skipped, group.first)
                continue
            if len(present) < len(chosen):
                missing = [nm for nm in chosen if nm not in group.names]
                raise LogError(f"{self.where}: message {group.first} carries {list(group.names)}: joints "
                               f"{missing} of the selected {list(chosen)} are missing; choose the joints "
                               "with --joints")
            n = len(group.names)
            n_pos, n_vel, n_eff = group.counts
            if n_pos != n and not (self.truth and n_pos == 0):
                raise LogError(f"{self.where}: message {group.first} has {n_pos} positions for {n} joint names")
            if n_eff != n:
                raise LogError(f"{self.where}: message {group.first} has {n_eff} efforts for {n} joint names; "
                               "the observers need the joint torque")
            if n_vel not in (0, n):
                raise LogError(f"{self.where}: message {group.first} has {n_vel} velocities for {n} joint "
                               "names")
            cols = [group.names.index(nm) for nm in chosen]
            idx, st, lt, p, v, e = group.arrays()
            if cols != list(range(n)):  # other joints in the message, or another order: take by name
                p, v, e = (p[:, cols] if n_pos else p), (v[:, cols] if n_vel else v), e[:, cols]
            pieces.append((idx, st, lt, p, v if n_vel else None, e, group.first, group.ascending))
        if not pieces:
            order = sorted(self.groups.values(), key=lambda g: g.first)
            seen = list(dict.fromkeys(nm for g in order for nm in g.names))
            raise LogError(f"{self.where}: no message carries the joints {list(chosen)}; joint names on the "
                           f"topic: {seen}")
        has_vel = {pc[4] is not None for pc in pieces}
        if len(has_vel) > 1:
            without = min(pc[6] for pc in pieces if pc[4] is None)
            raise LogError(f"{self.where}: message {without} has no velocities, others have; the arrays must "
                           "not change")
        if skipped:
            report.count("messages_without_joints", skipped,
                         f"{self.topic}: {skipped} message(s) carry none of the joints {list(chosen)} (first: "
                         f"message {first_skipped}); skipped them")
        # (a group's index strictly increases when it was stored so: no pass over it)
        in_order = len(pieces) == 1 and (pieces[0][7] or bool((np.diff(pieces[0][0]) > 0).all())) and not (
            log_time_order and (np.diff(pieces[0][2]) < 0).any())
        if in_order:  # one message shape, already in the order wanted
            def cat(i: int) -> np.ndarray:
                return pieces[0][i]  # type: ignore[return-value]
        else:
            msg_index = np.concatenate([pc[0] for pc in pieces])
            by_file_order = np.argsort(msg_index, kind="stable")
            if log_time_order:
                log_t = np.concatenate([pc[2] for pc in pieces])[by_file_order]
                by_file_order = by_file_order[np.argsort(log_t, kind="stable")]

            def cat(i: int) -> np.ndarray:
                return np.concatenate([pc[i] for pc in pieces])[by_file_order]  # type: ignore[misc]
        st, lt, pos, eff = cat(1), cat(2), cat(3), cat(5)
        vel = cat(4) if pieces[0][4] is not None else None
        if joints is None and drop_nonfinite and not self.truth:
            dead = np.zeros(len(chosen), dtype=bool)
            for arr in (pos, vel, eff):
                if arr is not None and arr.shape[1] == len(chosen) and len(arr) and not all_finite(arr):
                    dead |= (~np.isfinite(arr)).all(axis=0)
            if dead.any() and not dead.all():
                keep = np.flatnonzero(~dead)
                gone = [chosen[j] for j in np.flatnonzero(dead)]
                report.count("joints_not_finite", len(gone),
                             f"{self.topic}: joints {gone} are NaN/Inf in every message (no such interface); "
                             "left them out (--joints chooses the joints)")
                chosen = tuple(chosen[j] for j in keep)
                pos = pos[:, keep] if pos.shape[1] else pos
                eff = eff[:, keep]
                vel = None if vel is None else vel[:, keep]
        return chosen, st, lt, pos, vel, eff


def _decoded_ahead(batch: MessageBatch, layout: cdr.Layout
                   ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]] | None:
    """What :func:`decode_ahead` decoded for this batch with exactly ``layout`` (what
    :func:`cdr.decode_at` returns for it: the same bytes, the same layout), else None."""
    ahead = batch.prepared
    if ahead is None or ahead[0] is not layout:
        return None
    return ahead[1]  # type: ignore[no-any-return]


def decode_ahead(by_channel: Mapping[int, JointStateCollector], batch: MessageBatch) -> None:
    """A scanner worker's head start (:attr:`McapScanner.prepare`): each channel's messages in ``batch``
    of a fast collector, all of one byte length with a layout known, decoded with the first layout known
    for it — the one the collector tries first (``sub.prepared = (layout, decode_at's result)``). The
    collector uses the result only for that very layout (:func:`_decoded_ahead`), so what is read here
    from the collectors (which the main thread changes meanwhile) may be stale without harm."""
    for cid in batch.channels():
        coll = by_channel.get(cid)
        if coll is None or coll.kind != "fast":
            continue
        sub = batch.select(cid)
        lo, hi = sub.size_range()
        if len(sub) == 0 or lo != hi:
            continue
        known = coll.layouts.get(int(sub.sizes[0]))
        if known:  # (only ever appended to: the first stays the first)
            sub.prepared = (known[0], cdr.decode_at(sub.buf, sub.offsets + MESSAGE_HEADER, known[0], sub.runs()))


def collector_kind(channel: Channel, schema: Schema | None) -> str | None:
    """How a channel can be read as JointState: 'fast', 'generic', 'rosbags', 'json', or None (it cannot)."""
    if channel.message_encoding == "json":
        return "json"
    if channel.message_encoding != "cdr" or schema is None:
        return None
    if schema.encoding == "ros2msg":
        text = schema.data.decode("utf-8", errors="replace")
        if cdr.is_standard_joint_state(schema.name, text):
            return "fast"
        if {"header", "name", "position", "effort"} <= schema_fields(text):
            return "generic"
        return None
    if schema.encoding in ("ros2idl", ""):
        from .rosbag2_types import joint_state_kind
        return joint_state_kind(schema)
    return None


def _is_joint_state_type(schema: Schema | None) -> bool:
    return schema is not None and schema.name in (cdr.JOINT_STATE, "sensor_msgs/JointState")


def _align_reference(where: str, t_ns: np.ndarray, names: tuple[str, ...], gt: JointStateCollector,
                     clock: Clock, report: ReadReport, log_time_order: bool = False) -> np.ndarray | None:
    present = {nm for g in gt.groups.values() for nm in g.names}
    missing = [nm for nm in names if nm not in present]
    if missing:
        report.count("reference_missing", 1, f"ground truth {gt.topic} lacks joints {missing} "
                     f"(has {sorted(present)}); no reference torque")
        return None
    _names, g_st, g_lt, _pos, _vel, g_eff = gt.select(names, report, log_time_order=log_time_order)
    cut, g_t = choose_clock(g_st, g_lt, clock, ReadReport(gt.topic), gt.topic)
    if cut:
        g_eff = g_eff[cut:].copy()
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


def _description(data: bytes, encoding: str, where: str) -> str:
    if encoding == "json":
        obj = load_json(data, where)
        if not isinstance(obj, dict) or "data" not in obj:
            raise LogError(f"{where}: not a JSON std_msgs/String (no 'data' field)")
        return str(obj["data"])
    return cdr.decode_string(data, where)


def read_joint_states(where: Path, parts: Sequence[Part], *, topic: str | None = None,
                      ground_truth_topic: str = GROUND_TRUTH_TOPIC, joints: Sequence[str] | None = None,
                      clock: str = "auto", cutoff_hz: float | None = None, report: ReadReport,
                      fmt: str = "mcap", meta: Mapping[str, object] | None = None,
                      complete: Callable[[], bool] | None = None, log_time_order: bool = False) -> JointSamples:
    """Joint samples from the parts of one record (see the module docstring for the rules);
    ``log_time_order``: the messages in log-time order (a ``.db3``) rather than in storage order."""
    clock_mode = check_clock(clock)
    topics: dict[str, str] = {}                      # every topic seen → schema name
    collectors: dict[str, JointStateCollector] = {}
    description: str | None = None
    metadata: dict[str, dict[str, str]] = {}
    main_name = topic if topic is not None else JOINT_STATES_TOPIC
    for part_name, make_items in parts:
        schemas: dict[int, Schema] = {}
        by_channel: dict[int, JointStateCollector] = {}
        strings: dict[int, str] = {}
        keep_ids: set[int] = set()
        hints: dict[int, int] = {}  # channel id → messages the summary announces
        items = make_items(keep_ids)
        if isinstance(items, McapScanner) and items.threads:  # workers decode ahead what they can
            items.prepare = partial(decode_ahead, by_channel)
        for item in items:
            if isinstance(item, Schema):
                schemas[item.id] = item
            elif isinstance(item, Channel):
                schema = schemas.get(item.schema_id)
                topics[item.topic] = schema.name if schema is not None else item.message_encoding
                if item.topic == ROBOT_DESCRIPTION_TOPIC and item.topic != topic:
                    strings[item.id] = item.message_encoding
                    keep_ids.add(item.id)
                    continue
                main_topic = item.topic == main_name
                wanted = main_topic or item.topic == ground_truth_topic or (
                    topic is None and not item.topic.startswith(ESTIMATE_PREFIX) and _is_joint_state_type(schema))
                if not wanted:
                    continue
                kind = collector_kind(item, schema)
                if kind is None:
                    if main_topic:
                        enc = f"{schema.encoding} schema, " if schema is not None and schema.encoding else ""
                        raise LogError(
                            f"{part_name}: topic {item.topic} has {topics[item.topic]} ({enc}{item.message_encoding}"
                            f" messages), which does not read as {cdr.JOINT_STATE} (CDR or JSON with header, "
                            "name, position, effort); choose the joint-state topic")
                    continue
                coll = collectors.get(item.topic)
                if coll is None:
                    coll = collectors[item.topic] = JointStateCollector(
                        str(where), item.topic, kind, schema, truth=item.topic == ground_truth_topic)
                by_channel[item.id] = coll
                coll.expected += hints.get(item.id, 0)
                keep_ids.add(item.id)
            elif isinstance(item, Metadata):
                metadata[item.name] = dict(item.metadata)
            elif isinstance(item, MessageCounts):
                hints = item.by_channel
            elif isinstance(item, MessageBatch):
                for cid in item.channels():
                    if cid in by_channel:
                        by_channel[cid].add(item.select(cid), report)
                    elif cid in strings:
                        sub = decompress_messages(item.select(cid), str(where), report)
                        description = _description(sub.payload(len(sub) - 1),
                                                   strings[cid], f"{part_name}: topic {ROBOT_DESCRIPTION_TOPIC}")

    main = _choose_topic(where, topic, ground_truth_topic, topics, collectors)
    coll = collectors[main]
    names, stamps, log_times, q, qd, tau = coll.select(joints, report, log_time_order=log_time_order)
    cut, t_ns = choose_clock(stamps, log_times, clock_mode, report, main)
    if cut:  # (copies, as an index array took them)
        stamps, log_times, q, tau = stamps[cut:].copy(), log_times[cut:].copy(), q[cut:].copy(), tau[cut:].copy()
        qd = None if qd is None else qd[cut:].copy()
    ref = None
    gt = collectors.get(ground_truth_topic)
    if gt is not None and gt is not coll and gt.seen:
        ref = _align_reference(str(where), t_ns, names, gt, clock_mode, report, log_time_order)
    t, t0 = relative_seconds(t_ns)
    full_meta: dict[str, object] = {T0_KEY: t0, "format": fmt, "topic": main, "topics": topics,
                                    "decoder": coll.kind, **dict(meta or {})}
    if description is not None:
        full_meta["robot_description"] = description
    if metadata:
        full_meta["mcap_metadata"] = metadata
    report.info.update({"topic": main, "messages": coll.seen, "decoder": coll.kind,
                        "complete": True if complete is None else complete()})
    samples = finish_samples(t, q, qd, tau, names, source=f"{where} {main}", report=report, ref=ref,
                             meta=full_meta, record=f"message of {main}, index", cutoff_hz=cutoff_hz)
    # per kept sample, both clocks (ns): the first message of each run of equal times was kept
    if samples.t.size == t.size:  # none dropped: sample k is message k
        stamp_k, log_k = stamps, log_times
    else:
        first = np.searchsorted(t, samples.t, side="left")
        stamp_k, log_k = stamps[first], log_times[first]
    samples.meta["clock"] = {"t": samples.t, "stamp_ns": stamp_k, "log_ns": log_k,
                             "source": "log" if t_ns is log_times or np.array_equal(t_ns, log_times) else "stamp"}
    return samples


def _choose_topic(where: Path, topic: str | None, gt_topic: str, topics: Mapping[str, str],
                  collectors: Mapping[str, JointStateCollector]) -> str:
    listing = ", ".join(f"{k} ({v})" for k, v in sorted(topics.items())) or "none"
    if topic is not None:
        if topic not in collectors:
            raise LogError(f"{where}: no topic {topic}; topics: {listing}")
        chosen = topic
    elif JOINT_STATES_TOPIC in collectors:
        chosen = JOINT_STATES_TOPIC
    else:
        candidates = sorted(t for t in collectors if t != gt_topic)
        if not candidates:
            raise LogError(f"{where}: no {cdr.JOINT_STATE} topic; topics: {listing}; choose one with --topic")
        if len(candidates) > 1:
            raise LogError(f"{where}: several JointState topics {candidates}; choose one with --topic")
        chosen = candidates[0]
    if collectors[chosen].seen == 0:
        raise LogError(f"{where}: topic {chosen} has no messages")
    return chosen


def clock_times(samples: JointSamples) -> tuple[np.ndarray, np.ndarray] | None:
    """(log time ns, header stamp ns) of each of ``samples`` (also after cropping), from the reader's
    ``meta["clock"]``; None when the source has one clock only (tables, CAN logs)."""
    clock = samples.meta.get("clock")
    if not isinstance(clock, dict):
        return None
    t_all = np.asarray(clock["t"])
    if t_all is samples.t or (t_all.size == samples.t.size and np.array_equal(t_all, samples.t)):
        return np.asarray(clock["log_ns"]), np.asarray(clock["stamp_ns"])  # not cropped: every sample
    idx = np.searchsorted(t_all, samples.t)
    if idx.size == 0 or idx.max() >= t_all.size or not np.array_equal(t_all[idx], samples.t):
        return None
    return np.asarray(clock["log_ns"])[idx], np.asarray(clock["stamp_ns"])[idx]


__all__ = ["GROUND_TRUTH_TOPIC", "JOINT_STATES_TOPIC", "JointStateCollector", "clock_times", "collector_kind",
           "read_joint_states", "schema_fields"]
