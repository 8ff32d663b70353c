"""A reused output buffer for decompressed MCAP chunks: the pages of one chunk serve the next.

A chunk decompressed into a fresh ``bytes`` or ``bytearray`` of 4 MiB or more gets a fresh mapping from
glibc (:mod:`fto_fmi.analysis.memory` fixes the mmap threshold at 4 MiB), and the kernel then faults it in
page by page: 1 024 minor page faults per 4 MiB chunk, each chunk anew. A :class:`ChunkBuffer` keeps one
anonymous mapping and hands out its first ``size`` bytes again and again:

- its capacity is rounded up to whole 2 MiB huge pages (and grows by at least an eighth), so a chunk a few
  bytes longer than the last (a recorder's chunks vary by a few hundred bytes around its chunk size) does
  not replace it;
- the whole huge pages the chunk fills are advised as transparent huge pages (``MADV_HUGEPAGE``; the kernel
  aligns an anonymous mapping whose length is a multiple of 2 MiB), so filling 4 MiB costs two faults, not
  1 024; the tail past the last whole huge page stays in 4 KiB pages, so the resident size is what the
  chunk uses (rounded up to 4 KiB), as with a ``bytearray``.

Below :data:`SMALL` bytes (or where anonymous mappings or ``madvise`` are missing) it is a plain
``bytearray``. Sizes in bytes.
"""

from __future__ import annotations

import mmap

#: bytes: a transparent huge page (x86-64, arm64 with 4 KiB pages)
HUGE_PAGE = 2 << 20
#: bytes: below, a plain bytearray (glibc serves it from the heap, whose pages are reused anyway)
SMALL = 1 << 20


class ChunkBuffer:
    """One reusable, writable buffer: :meth:`view` gives its first ``size`` bytes (the contents of the
    previous use are overwritten by the next; a caller must be done with one view before it asks for
    another)."""

    def __init__(self) -> None:
        self._store: bytearray | mmap.mmap = bytearray()
        self._advised = 0  #: bytes from the start advised as huge pages

    @property
    def capacity(self) -> int:
        """Bytes the buffer holds before it must be replaced."""
        return len(self._store)

    def view(self, size: int) -> memoryview:
        """A writable view of ``size`` (>= 0) bytes of the buffer, replaced by a larger one when needed."""
        if size > len(self._store):
            self._store, self._advised = _allocate(max(size, len(self._store) + len(self._store) // 8)), 0
        if isinstance(self._store, mmap.mmap):
            whole = size // HUGE_PAGE * HUGE_PAGE  # the huge pages this chunk fills entirely
            if whole > self._advised:
                _advise_huge(self._store, self._advised, whole - self._advised)
                self._advised = whole
        return memoryview(self._store)[:size]


def _allocate(size: int) -> bytearray | mmap.mmap:
    """A zeroed (or untouched anonymous) buffer of at least ``size`` bytes."""
    if size < SMALL:
        return bytearray(size)
    length = -(-size // HUGE_PAGE) * HUGE_PAGE
    try:
        return mmap.mmap(-1, length, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (OSError, ValueError, AttributeError):  # pragma: no cover - no anonymous mappings here
        return bytearray(size)


def _advise_huge(store: mmap.mmap, start: int, length: int) -> None:
    """``MADV_HUGEPAGE`` on ``length`` bytes from ``start`` (a no-op where the platform has no THP)."""
    advice = getattr(mmap, "MADV_HUGEPAGE", None)
    if advice is None:  # pragma: no cover - not Linux
        return
    try:
        store.madvise(advice, start, length)
    except OSError:  # pragma: no cover - THP compiled out of the kernel: plain pages, same contents
        pass


__all__ = ["HUGE_PAGE", "SMALL", "ChunkBuffer"]
