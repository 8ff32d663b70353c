"""Raw, chunk-by-chunk MCAP scanning: schemas, channels, metadata and batches of message records.

One pass over the file, one chunk in memory at a time (memory is bounded by the chunk size, not the file
size). Messages are not decoded here: each chunk becomes a :class:`MessageBatch` (the decompressed chunk
bytes plus NumPy arrays of record offsets, channel ids, log times and payload lengths) that readers slice
with vectorised operations. Used by the JointState reader, by :meth:`McapWriter.copy_from` and by ``info``.

With ``threads`` (the JointState reader's :data:`READ_THREADS`), the next chunks are read ahead (a few
chunks in memory, not one) and decompressed, CRC-checked and located through their message indexes in a
thread pool (zstandard, lz4 and NumPy's loops release the GIL), where a reader's hook
(:attr:`McapScanner.prepare`) may also decode them ahead; chunks are still handed out, and their damage
raised, in file order — the first damaged chunk's one-line error, after every item before it, as without
workers (a worker that fails leaves the chunk to the scan, which names the damage as it always has).

Damage: bad magic → :class:`LogError`; a file that ends inside a record (a recorder killed mid-write) →
:class:`LogError` naming the byte offset, or, with ``allow_truncated=True``, a counted warning
(``truncated``) and the complete records before it.
"""

from __future__ import annotations

import os
import struct
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Metadata, Schema

from ..errors import LogError
from .chunk_buffer import ChunkBuffer
from .report import ReadReport
from .strided import even_runs, gather

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_METADATA, OP_DATA_END = 0x07, 0x0C, 0x0F
#: Message record: opcode u8, length u64, channel u16, sequence u32, log_time u64, publish_time u64, data
MESSAGE_HEADER = 31
#: Worker threads a JointState read decompresses chunks in, ahead of the decoding (one per core, up to 2:
#: the main thread decodes meanwhile).
READ_THREADS = max(min(os.cpu_count() or 1, 2), 1)
#: Largest record this reader loads (a corrupt length field must not allocate the machine away).
RECORD_LIMIT = 1 << 30

try:  # the same CRC-32 as zlib's (IEEE 802.3, as MCAP specifies), several times faster
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; a platform without its wheel
    from zlib import crc32

_BQ = struct.Struct("<BQ")
#: A step of the scan (:meth:`McapScanner._steps`): its kind and what it needs.
_Step = tuple[str, Any]
_UNKNOWN: Any = object()  #: MessageBatch.runs_cache before it is computed


@dataclass
class MessageBatch:
    """The message records of one chunk (or one unchunked message): ``buf`` holds them at ``offsets``."""

    buf: np.ndarray          #: uint8, the decompressed chunk records
    #: int64 [B], start of each message record (its opcode byte); payloads are read at offsets + 31, and a
    #: batch from another storage (``.db3``) holds bare payloads, its offsets 31 before each
    offsets: np.ndarray
    channel_ids: np.ndarray  #: uint16 [B]
    log_times: np.ndarray    #: int64 [B], ns
    sizes: np.ndarray        #: int64 [B], payload (message data) bytes
    file_offset: int         #: where the chunk record starts in the file, bytes
    #: :func:`~fto_fmi.logs.strided.even_runs` of ``offsets`` once known (None: irregular)
    runs_cache: Any = field(default=_UNKNOWN, repr=False, compare=False)
    #: :meth:`select` results by channel id, once made (a worker may make them ahead: :meth:`split`)
    selected: dict[int, MessageBatch] = field(default_factory=dict, repr=False, compare=False)
    #: what a reader's worker-side hook (:attr:`McapScanner.prepare`) worked out ahead for this batch
    #: (e.g. its messages decoded), for the reader to use or ignore; None: nothing
    prepared: Any = field(default=None, repr=False, compare=False)
    #: :meth:`channels` and :meth:`size_range` once computed (a batch's arrays are not changed after it is made)
    channels_cache: list[int] | None = field(default=None, repr=False, compare=False)
    size_range_cache: tuple[int, int] | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return int(self.offsets.size)

    def runs(self) -> list[tuple[int, int, int]] | None:
        """The records as evenly spaced runs (:func:`~fto_fmi.logs.strided.even_runs`; None: irregular),
        computed once per batch."""
        if self.runs_cache is _UNKNOWN:
            self.runs_cache = even_runs(self.offsets)
        return self.runs_cache  # type: ignore[no-any-return]

    def select(self, channel_id: int) -> MessageBatch:
        """The messages of one channel, in file order."""
        got = self.selected.get(channel_id)
        if got is not None:
            return got
        keep = self.channel_ids == channel_id
        if keep.all():
            return self
        got = MessageBatch(self.buf, self.offsets[keep], self.channel_ids[keep], self.log_times[keep],
                           self.sizes[keep], self.file_offset)
        self.selected[channel_id] = got
        return got

    def channels(self) -> list[int]:
        """The channel ids of the batch's messages, ascending (computed once per batch)."""
        if self.channels_cache is None:
            if len(self) and int(self.channel_ids.min()) == int(self.channel_ids.max()):
                self.channels_cache = [int(self.channel_ids[0])]
            else:
                self.channels_cache = np.flatnonzero(np.bincount(self.channel_ids)).tolist()
        return list(self.channels_cache)

    def size_range(self) -> tuple[int, int]:
        """(smallest, largest) payload size of the batch's messages in bytes, computed once per batch;
        (0, -1) for an empty batch."""
        if self.size_range_cache is None:
            self.size_range_cache = (int(self.sizes.min()), int(self.sizes.max())) if len(self) else (0, -1)
        return self.size_range_cache

    def payload(self, i: int) -> bytes:
        """Message data of record i."""
        start = int(self.offsets[i]) + MESSAGE_HEADER
        return self.buf[start:start + int(self.sizes[i])].tobytes()

    def payload_rows(self, index: np.ndarray, size: int) -> np.ndarray:
        """Payloads of records ``index`` (all ``size`` bytes long) as a [len(index), size] uint8 array.

        Runs of evenly spaced records (the usual layout) are copied through strided views; irregular
        layouts fall back to one fancy-index gather."""
        starts = self.offsets[index] + MESSAGE_HEADER
        n = starts.size
        if n < 3:
            return self.buf[starts[:, None] + np.arange(size)]
        step = np.diff(starts)
        # run boundaries: where the spacing changes
        cuts = np.flatnonzero(step[1:] != step[:-1]) + 1
        if cuts.size > n // 8:
            return self.buf[starts[:, None] + np.arange(size)]
        out = np.empty((n, size), dtype=np.uint8)
        bounds = np.concatenate([[0], cuts, [n]])
        i = 0
        for k in range(bounds.size - 1):
            lo, hi = max(int(bounds[k]), i), int(bounds[k + 1]) + 1
            hi = min(hi, n)
            if hi - lo <= 0:
                continue
            stride = int(starts[lo + 1] - starts[lo]) if hi - lo > 1 else size
            if stride < size:
                return self.buf[starts[:, None] + np.arange(size)]
            out[lo:hi] = np.lib.stride_tricks.as_strided(self.buf[int(starts[lo]):], shape=(hi - lo, size),
                                                         strides=(stride, 1), writeable=False)
            i = hi
        return out

    def records(self) -> tuple[np.ndarray, np.ndarray]:
        """(bytes of all records back to back, start of each in it) — for copying raw messages."""
        lengths = self.sizes + MESSAGE_HEADER
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        total = int(lengths.sum())
        gather = np.repeat(self.offsets - starts, lengths) + np.arange(total)
        return self.buf[gather], starts


def _batch(buf: np.ndarray, offsets: list[int] | np.ndarray, file_offset: int,
           log_times: np.ndarray | None = None) -> MessageBatch:
    off = np.asarray(offsets, dtype=np.int64)
    if off.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return MessageBatch(buf, empty, np.zeros(0, dtype=np.uint16), empty, empty, file_offset)
    # a record inside a chunk (or one top-level message) is < RECORD_LIMIT bytes: its length fits 4 bytes
    runs = even_runs(off)
    length = gather(buf, off, 1, "<u4", runs).astype(np.int64)
    chan = gather(buf, off, 9, "<u2", runs)
    log_time = gather(buf, off, 15, "<i8", runs) if log_times is None else log_times
    return MessageBatch(buf, off, chan, log_time, length - 22, file_offset, runs)


def _summary_counts(fh: BinaryIO) -> MessageCounts | None:
    """The Statistics record's messages per channel from the summary section the footer points to (the
    file position is restored); None without a footer, summary or statistics, or on any damage there."""
    from mcap.records import Statistics

    try:
        size = fh.seek(0, 2)
        if size < 8 + 9 + 20 + 8:
            return None
        fh.seek(size - 8 - 20 - 9)
        tail = fh.read(9 + 20 + 8)
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
            return None
        summary_start = struct.unpack_from("<Q", tail, 9)[0]
        if not 8 <= summary_start < size - len(tail) or size - len(tail) - summary_start > RECORD_LIMIT:
            return None
        fh.seek(summary_start)
        summary = fh.read(size - len(tail) - summary_start)
        pos = 0
        while pos + 9 <= len(summary):
            opcode, length = _BQ.unpack_from(summary, pos)
            if opcode == 0x0B:  # Statistics
                stats = _parse(Statistics, memoryview(summary)[pos + 9:pos + 9 + length])
                counts = {int(k): int(v) for k, v in stats.channel_message_counts.items()  # type: ignore[attr-defined]
                          if 0 < int(v) <= HINT_LIMIT}
                return MessageCounts(counts)
            pos += 9 + length
        return None
    except Exception:  # noqa: BLE001 - a damaged summary is no hint; the records are read as always
        return None
    finally:
        fh.seek(0)


def _parse(cls: type, content: bytes | memoryview) -> object:
    return cls.read(ReadDataStream(BytesIO(bytes(content))))  # type: ignore[attr-defined]


def _decompress(compression: str, data: bytes, size: int, where: str) -> bytes:
    try:
        if compression == "":
            return data
        if compression == "zstd":
            import zstandard
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if compression == "lz4":
            import lz4.frame
            return lz4.frame.decompress(data)  # type: ignore[no-any-return]
    except Exception as exc:  # noqa: BLE001 - the codecs raise their own types; report one line
        raise LogError(f"{where}: chunk does not decompress ({compression}: {exc}); the file is damaged"
                       ) from None
    raise LogError(f"{where}: unsupported chunk compression {compression!r} (zstd, lz4 or none)")


def _zstd_into(data: memoryview, size: int, holder: ChunkBuffer) -> memoryview | None:
    """A zstd chunk decompressed into the reused buffer ``holder`` (:class:`~fto_fmi.logs.chunk_buffer.
    ChunkBuffer`: no fresh pages per chunk), or None when it does not decompress to exactly ``size``
    bytes — then :func:`_decompress` decompresses it again and names the problem as it always has."""
    import zstandard

    out = holder.view(size)
    try:
        with zstandard.ZstdDecompressor().stream_reader(data, read_size=max(len(data), 1)) as reader:
            done = 0
            while done < size:
                got = reader.readinto(out[done:])
                if not got:
                    return None
                done += got
            if reader.read(1):
                return None  # more than the header says
    except Exception:  # noqa: BLE001 - zstandard raises its own and ValueError; the fallback names it
        return None
    return out


def _inflate(compression: str, data: memoryview, size: int, holder: ChunkBuffer | None
             ) -> bytes | memoryview | None:
    """A chunk's records decompressed (in a worker thread: zstandard and lz4 release the GIL), or None
    when they do not decompress to exactly ``size`` bytes (the scan then decompresses in line and names
    the damage as without workers)."""
    try:
        if compression == "zstd" and holder is not None:
            return _zstd_into(data, size, holder)
        out = _decompress(compression, bytes(data), size, "")
    except Exception:  # noqa: BLE001 - any failure is named by the in-line decompression
        return None
    return out if len(out) == size else None


def _indexed(raw: bytes | memoryview, indexes: list[bytes], known: set[int] | frozenset[int]
             ) -> tuple[np.ndarray, np.ndarray] | None:
    """(record offsets in file order, log times) from the chunk's message indexes, or None when they
    cannot be trusted (a channel not in ``known``, an offset that is not a message record)."""
    offs, times = [], []
    for content in indexes:
        if len(content) < 6:
            return None
        cid, nbytes = struct.unpack_from("<HI", content, 0)
        if cid not in known or nbytes % 16 or 6 + nbytes > len(content):
            return None
        pairs = np.frombuffer(content, dtype="<u8", count=nbytes // 8, offset=6).reshape(-1, 2)
        times.append(pairs[:, 0])
        offs.append(pairs[:, 1])
    if not offs:
        return None
    off = np.concatenate(offs).view(np.int64)  # (a fresh array: viewed, not copied; < 0 is refused)
    order = np.argsort(off, kind="stable")
    off = off[order]
    buf = np.frombuffer(raw, dtype=np.uint8)
    if off.size and (off[0] < 0 or off[-1] + MESSAGE_HEADER > len(raw) or (buf[off] != OP_MESSAGE).any()):
        return None
    return off, np.concatenate(times).view(np.int64)[order]


def _indexed_batch(raw: bytes | memoryview, indexes: list[bytes] | None, known: set[int] | frozenset[int],
                   pos: int) -> MessageBatch | None:
    """The chunk's messages located through its message indexes (no record walk), or None when the
    indexes cannot be trusted (:func:`_indexed`; records outside the chunk or overlapping)."""
    located = _indexed(raw, indexes, known) if indexes else None
    if located is None:
        return None
    batch = _batch(np.frombuffer(raw, dtype=np.uint8), located[0], pos, located[1])
    ends = batch.offsets + MESSAGE_HEADER + batch.sizes
    if (batch.sizes >= 0).all() and (ends[:-1] <= batch.offsets[1:]).all() and ends[-1] <= len(raw):
        return batch
    return None


@dataclass
class _Prepared:
    """A chunk a worker decompressed, whose CRC matched (or it has none): its records and, when its
    message indexes could be trusted with the channels known before it, its batch (else None)."""

    raw: bytes | memoryview
    batch: MessageBatch | None


def _prepare(compression: str, data: memoryview, size: int, crc: int, holder: ChunkBuffer | None,
             indexes: list[bytes] | None, known: frozenset[int], pos: int,
             prepare: Callable[[MessageBatch], None] | None = None) -> _Prepared | bytes | memoryview | None:
    """A worker's share of a chunk: decompressed (None: it does not decompress to ``size`` bytes), CRC
    checked (a mismatch: the bare records, for the scan to name), then located through its indexes.
    The channels ``known`` are those defined before the chunk at the top level of the file and those the
    scan knew when it handed the chunk out: a subset of what it knows when the chunk's turn comes, so a
    batch found here is the one it would find.
    The batch is split by channel (each with its runs) and handed to the reader's ``prepare`` hook."""
    raw = _inflate(compression, data, size, holder)
    if raw is None or (crc and crc32(raw) != crc):
        return raw
    try:
        batch = _indexed_batch(raw, indexes, known, pos)
    except Exception:  # noqa: BLE001 - (never expected) the scan then redoes the chunk in line
        return raw
    if batch is not None:
        for cid in batch.channels():
            batch.select(cid).runs()
        if prepare is not None:
            try:
                prepare(batch)
            except Exception:  # noqa: BLE001 - a hook's failure costs only its head start
                for sub in (batch, *batch.selected.values()):
                    sub.prepared = None
    return _Prepared(raw, batch)


class ChunkHeader(NamedTuple):
    """The fixed fields of a Chunk record's content, ahead of its (compressed) records."""

    start_ns: int     #: message start time, ns
    end_ns: int       #: message end time, ns
    size: int         #: uncompressed size, bytes
    crc: int          #: CRC-32 of the uncompressed records (0: none)
    compression: str  #: "", "zstd" or "lz4"
    data_start: int   #: offset of the compressed records in the content
    data_len: int     #: their length, bytes


def chunk_header(content: bytes | memoryview) -> ChunkHeader:
    """The header of a Chunk record's ``content``; raises ``struct.error`` or ``UnicodeDecodeError`` when it
    is cut short or its compression name is not text (the callers name the damage)."""
    start, end, size, crc = struct.unpack_from("<QQQI", content, 0)
    (clen,) = struct.unpack_from("<I", content, 28)
    compression = bytes(content[32:32 + clen]).decode()
    (dlen,) = struct.unpack_from("<Q", content, 32 + clen)
    return ChunkHeader(start, end, size, crc, compression, 40 + clen, dlen)


def _submit(pool: ThreadPoolExecutor, chunk: tuple[bytes, int, list[bytes] | None, frozenset[int]],
            holder: ChunkBuffer | None, prepare: Callable[[MessageBatch], None] | None = None
            ) -> Future[_Prepared | bytes | memoryview | None] | None:
    """The chunk record ``content`` decompressing in ``pool``; None when it needs no worker (stored
    uncompressed, an unknown compression, a malformed header: :meth:`McapScanner._chunk` says so)."""
    content, pos, indexes, known = chunk
    try:
        head = chunk_header(content)
    except (struct.error, UnicodeDecodeError):
        return None
    start, dlen = head.data_start, head.data_len
    if head.size > RECORD_LIMIT or start + dlen > len(content) or head.compression not in ("zstd", "lz4"):
        return None
    return pool.submit(_prepare, head.compression, memoryview(content)[start:start + dlen], head.size, head.crc,
                       holder, indexes, known, pos, prepare)


@dataclass
class RawChunk:
    """A chunk passed through undecoded (``raw_chunks=True``): its record content, still compressed, and
    the contents of the message-index records that followed it (all of whose channels are known)."""

    content: bytes
    file_offset: int
    indexes: list[bytes]

    def channel_counts(self) -> dict[int, int]:
        """Channel id → messages in this chunk (from the message indexes)."""
        out: dict[int, int] = {}
        for content in self.indexes:
            cid, nbytes = struct.unpack_from("<HI", content, 0)
            out[cid] = out.get(cid, 0) + nbytes // 16
        return out

    def header(self) -> tuple[int, int, int, str, int]:
        """(message start time ns, end time ns, uncompressed size, compression, compressed size)."""
        head = chunk_header(self.content)
        return head.start_ns, head.end_ns, head.size, head.compression, head.data_len


@dataclass
class MessageCounts:
    """Messages per channel id as the file's summary (Statistics record) states them: a hint for sizing
    arrays, never trusted as data (a reader still counts what it reads)."""

    by_channel: dict[int, int]


#: Largest per-channel count taken from a summary as a sizing hint (beyond it: no hint).
HINT_LIMIT = 1 << 26

Item = Schema | Channel | Metadata | MessageBatch | RawChunk | MessageCounts


class McapScanner:
    """Iterate an MCAP file's schemas, channels, metadata and message batches in file order."""

    def __init__(self, path: str | Path, report: ReadReport | None = None, *,
                 allow_truncated: bool = False, raw_chunks: bool = False, reuse_buffer: bool = False,
                 counts: bool = False, threads: int = 0) -> None:
        self.path = Path(path)
        self.raw_chunks = raw_chunks  #: yield indexed chunks of known channels as RawChunk, undecoded
        self.report = report or ReadReport(str(path))
        self.allow_truncated = allow_truncated
        self.messages_seen = 0
        self.complete = False  #: True once the footer was reached
        self.indexed_chunks = 0  #: chunks located through their message indexes (no record walk)
        self._known: set[int] = set()
        #: decompress every zstd chunk into one buffer, overwritten by the next chunk: for a reader that
        #: is done with a chunk's batches (copies out what it keeps) before it asks for the next item
        self.reuse_buffer = reuse_buffer
        self.counts = counts  #: first yield the summary's :class:`MessageCounts`, when the file has one
        self._holder = ChunkBuffer()  #: the reused buffer of the in-line decompression
        #: a reader's hook run in the worker on each batch it locates ahead (sets ``batch.prepared``;
        #: must only read shared state, and its result must be one the reader checks before use)
        self.prepare: Callable[[MessageBatch], None] | None = None
        #: worker threads decompressing the next chunks while the current one is used (0: none, in line)
        self.threads = max(int(threads), 0)
        #: chunks decompressed ahead of the one in use (each a reused buffer with ``reuse_buffer``)
        self.read_ahead = max(self.threads, 1) + 1

    def _truncated(self, where: int, what: str) -> None:
        msg = (f"{self.path}: file ends inside {what} at byte {where} (after {self.messages_seen} "
               "complete messages); the recording was cut off")
        if not self.allow_truncated:
            raise LogError(msg + "; pass allow_truncated=True (CLI --allow-truncated) to keep what precedes it")
        self.report.count("truncated", 1, msg + "; kept the complete records before it")

    def __iter__(self) -> Iterator[Item]:
        try:
            fh = open(self.path, "rb")  # noqa: SIM115 - closed in finally
        except OSError as exc:
            raise LogError(f"{self.path}: cannot open ({exc.strerror})") from None
        try:
            if self.counts:
                hint = _summary_counts(fh)
                if hint is not None:
                    yield hint
            yield from self._scan(fh)
        finally:
            fh.close()

    def _scan(self, fh: BinaryIO) -> Iterator[Item]:
        """The items of the file's records in order; with :attr:`threads`, the next chunks are read ahead
        and decompressed in a thread pool while the current one's items are used (each chunk is still
        checked and yielded in file order, so the first damage met is the error raised, as without)."""
        step: _Step | None  # None: the steps ran out
        if self.threads <= 0:
            for step in self._steps(fh):
                yield from self._run(step, None)
            return
        pool = ThreadPoolExecutor(max_workers=self.threads, thread_name_prefix="mcap-inflate")
        ahead: deque[tuple[_Step, Future[_Prepared | bytes | memoryview | None] | None]] = deque()
        steps = self._steps(fh)
        ring: list[ChunkBuffer] = []  # reused buffers: one per chunk in flight, one for the chunk in use
        slot = 0
        try:
            while True:
                while len(ahead) <= self.read_ahead:
                    step = next(steps, None)
                    if step is None:
                        break
                    job = None
                    if step[0] == "chunk" and not self.raw_chunks:
                        if self.reuse_buffer and len(ring) < self.read_ahead + 1:
                            ring.append(ChunkBuffer())
                        content, pos, indexes, known = step[1]  # + channels met inside earlier chunks
                        job = _submit(pool, (content, pos, indexes, known | frozenset(self._known)),
                                      ring[slot] if self.reuse_buffer else None, self.prepare)
                        slot = (slot + 1) % (self.read_ahead + 1)
                    ahead.append((step, job))
                    if step[0] in ("end", "error"):
                        break
                if not ahead:
                    return
                step, job = ahead.popleft()
                yield from self._run(step, job)
                if step[0] in ("end", "error"):
                    return
        finally:
            for _step, job in ahead:  # (a job running writes into a ring buffer: let it finish first)
                if job is not None:
                    job.cancel()
            pool.shutdown(wait=True, cancel_futures=True)

    def _steps(self, fh: BinaryIO) -> Iterator[_Step]:
        """The file's records as steps for :meth:`_run`, read ahead of their use; damage found while
        reading is a step too (raised when its turn comes, after every record before it)."""
        magic = fh.read(8)
        if magic != MAGIC:
            yield ("error", LogError(f"{self.path}: not an MCAP file (bad magic bytes {magic[:8]!r}); "
                                     "check the file name and format"))
            return
        pos = 8
        pending: tuple[bytes, int] | None = None   # a chunk waiting for the message indexes after it
        indexes: list[bytes] = []
        known: frozenset[int] = frozenset()  # channel ids defined so far at the top level
        while True:
            head = fh.read(9)
            if len(head) < 9:
                if pending is not None:  # its indexes may be cut off: walk it instead
                    yield ("chunk", (pending[0], pending[1], None, known))
                yield ("end", (pos, "the data section (no footer)" if not head else "a record header"))
                return
            opcode, length = _BQ.unpack(head)
            if length > RECORD_LIMIT:
                yield ("error", LogError(f"{self.path}: record at byte {pos} claims {length} bytes; the file "
                                         "is damaged"))
                return
            content = fh.read(length)
            if len(content) < length:
                if pending is not None:
                    yield ("chunk", (pending[0], pending[1], None, known))
                yield ("end", (pos, f"a record (opcode 0x{opcode:02x})"))
                return
            if opcode == OP_MESSAGE_INDEX and pending is not None:
                indexes.append(content)
                pos += 9 + length
                continue
            if pending is not None:
                yield ("chunk", (pending[0], pending[1], indexes, known))
                pending, indexes = None, []
            if opcode == OP_FOOTER:
                yield ("end", None)
                return
            if opcode in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                if opcode == OP_CHANNEL and len(content) >= 2:  # (its id: the record's first field)
                    known = known | {struct.unpack_from("<H", content, 0)[0]}
                yield ("small", (opcode, content, pos))
            elif opcode == OP_MESSAGE:
                if length < 22:
                    yield ("error", LogError(f"{self.path}: message record at byte {pos} too short; the file "
                                             "is damaged"))
                    return
                yield ("message", (head + content, pos))
            elif opcode == OP_CHUNK:
                pending = (content, pos)
            pos += 9 + length

    def _run(self, step: _Step, job: Future[_Prepared | bytes | memoryview | None] | None) -> Iterator[Item]:
        """The items of one step of :meth:`_steps` (``job``: its chunk being decompressed, if any)."""
        kind, arg = step
        if kind == "small":
            yield self._small(*arg)
        elif kind == "message":
            buf = np.frombuffer(arg[0], dtype=np.uint8)
            self.messages_seen += 1
            yield _batch(buf, [0], arg[1])
        elif kind == "chunk":
            content, pos, indexes, _known = arg
            if indexes is None:
                yield from self._chunk(content, pos, None, job)
            else:
                yield from self._pending((content, pos), indexes, job)
        elif kind == "end":
            if arg is None:
                self.complete = True
            else:
                self._truncated(*arg)
        else:
            raise arg

    def _pending(self, pending: tuple[bytes, int], indexes: list[bytes],
                 job: Future[_Prepared | bytes | memoryview | None] | None = None) -> Iterator[Item]:
        if self.raw_chunks and indexes and all(
                len(c) >= 6 and struct.unpack_from("<H", c, 0)[0] in self._known for c in indexes):
            raw = RawChunk(pending[0], pending[1], indexes)
            self.messages_seen += sum(raw.channel_counts().values())
            yield raw
        else:
            yield from self._chunk(pending[0], pending[1], indexes, job)

    def expand(self, raw: RawChunk) -> Iterator[Item]:
        """The records of a :class:`RawChunk`, decoded as if ``raw_chunks`` were off."""
        self.messages_seen -= sum(raw.channel_counts().values())
        yield from self._chunk(raw.content, raw.file_offset, raw.indexes)

    def _small(self, opcode: int, content: bytes, pos: int) -> Item:
        cls = {OP_SCHEMA: Schema, OP_CHANNEL: Channel, OP_METADATA: Metadata}[opcode]
        try:
            record = _parse(cls, content)
        except Exception as exc:  # noqa: BLE001 - mcap raises struct/Unicode errors on damage
            raise LogError(f"{self.path}: malformed {cls.__name__} record at byte {pos} ({exc})") from None
        if isinstance(record, Channel):
            self._known.add(record.id)
        return record  # type: ignore[return-value]

    def _chunk(self, content: bytes, pos: int, indexes: list[bytes] | None,
               job: Future[_Prepared | bytes | memoryview | None] | None = None) -> Iterator[Item]:
        where = f"{self.path}: chunk at byte {pos}"
        try:
            _start, _end, size, crc, compression, data_start, dlen = chunk_header(content)
        except (struct.error, UnicodeDecodeError):
            raise LogError(f"{where}: malformed chunk header; the file is damaged") from None
        if size > RECORD_LIMIT or data_start + dlen > len(content):
            raise LogError(f"{where}: malformed chunk header; the file is damaged")
        raw: bytes | memoryview | None = None
        prepared: _Prepared | None = None
        if job is not None:  # decompressed in the pool (None there: damaged, named below as always)
            got = job.result()
            if isinstance(got, _Prepared):
                prepared, raw = got, got.raw
            else:
                raw = got
        elif self.reuse_buffer and compression == "zstd":
            raw = _zstd_into(memoryview(content)[data_start:data_start + dlen], size, self._holder)
        if raw is None:
            raw = _decompress(compression, content[data_start:data_start + dlen], size, where)
        if len(raw) != size:
            raise LogError(f"{where}: decompressed to {len(raw)} bytes, header says {size}; damaged")
        if prepared is None and crc and crc32(raw) != crc:
            raise LogError(f"{where}: CRC mismatch; the file is damaged")
        batch = prepared.batch if prepared is not None else None
        if batch is None:
            batch = _indexed_batch(raw, indexes, self._known, pos)
        if batch is not None:
            self.indexed_chunks += 1
            self.messages_seen += len(batch)
            yield batch
            return
        offsets: list[int] = []
        off, n = 0, len(raw)
        unpack = _BQ.unpack_from
        while off < n:
            if off + 9 > n:
                raise LogError(f"{where}: record at chunk offset {off} is cut short; the file is damaged")
            opcode, length = unpack(raw, off)
            end = off + 9 + length
            if end > n:
                raise LogError(f"{where}: record at chunk offset {off} runs past the chunk; damaged")
            if opcode == OP_MESSAGE:
                if length < 22:
                    raise LogError(f"{where}: message record at chunk offset {off} too short; damaged")
                offsets.append(off)
            elif opcode in (OP_SCHEMA, OP_CHANNEL):
                if offsets:  # keep file order: messages before this record first
                    yield self._emit(raw, offsets, pos)
                    offsets = []
                yield self._small(opcode, memoryview(raw)[off + 9:end], pos)  # type: ignore[arg-type]
            off = end
        if offsets:
            yield self._emit(raw, offsets, pos)

    def _emit(self, raw: bytes | memoryview, offsets: list[int], pos: int) -> MessageBatch:
        self.messages_seen += len(offsets)
        return _batch(np.frombuffer(raw, dtype=np.uint8), offsets, pos)
