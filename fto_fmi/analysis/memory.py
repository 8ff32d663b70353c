"""Keep a long analysis' resident memory near what it holds: glibc's allocator, left to itself, raises its
mmap threshold after the first large array is freed and then serves arrays of up to 32 MB from the heap,
where freed blocks stay resident (a 10⁶-sample MCAP read left ~150 MB of freed heap resident, and the
peak 65 MB higher). :func:`return_freed_memory` fixes the threshold so that large arrays are mapped and
unmapped on their own, and the heap's free top is returned past 5 MiB. A no-op where the C library is not
glibc.

The thresholds are chosen by measurement (``tools/bench_page_faults.py``, a 10^6-sample ``analyze`` with
every output): at glibc's initial 4 MiB / 1 MiB every allocation of 4 MiB or more was a fresh mapping the
kernel faulted in page by page, and a freed block of 1 MiB or more at a heap's top was returned and faulted
in again by the next — 200 000–300 000 minor faults, most in the writers' per-chunk buffers of just over
4 MiB. At 6 MiB / 5 MiB: 60–80 % fewer faults, 0.6–2 CPU-s less, 11–17 MB more peak RSS (with every
output: 274 → 285 MB on the reader's branch, 324 → 341 MB with the figures in two children; the goal is
350 MB), far from the ~150 MB glibc's own sliding threshold kept. A buffer its owner reuses (the MCAP
reader's :class:`~fto_fmi.logs.chunk_buffer.ChunkBuffer`) saves its faults at any threshold."""

from __future__ import annotations

import ctypes
import os

#: glibc's mallopt parameters (malloc.h).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

#: bytes: allocations from this size on get their own mapping (fixed: glibc would raise it to 32 MiB);
#: above the writers' chunk buffers of 4 MiB and a few bytes.
MMAP_THRESHOLD = 6 << 20
#: bytes of free heap top kept before it is returned to the system.
TRIM_THRESHOLD = 5 << 20


def return_freed_memory() -> bool:
    """Fix glibc's mmap and trim thresholds for this process (see the module docstring); False where
    that is not possible (not glibc)."""
    try:  # glibc's own name for itself (ctypes.util.find_library would run ldconfig in a child: ~10 ms)
        if not os.confstr("CS_GNU_LIBC_VERSION"):
            return False
        mallopt = ctypes.CDLL(None).mallopt  # this process' symbols: the C library's among them
    except (OSError, ValueError, AttributeError, TypeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
