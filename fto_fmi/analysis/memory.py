"""Keep a long analysis' resident memory near what it holds: glibc's allocator, left to itself, raises its
mmap threshold after the first large array is freed and then serves arrays of up to 32 MB from the heap,
where freed blocks stay resident (a 10⁶-sample MCAP read left ~150 MB of freed heap resident, and the
peak 65 MB higher). :func:`return_freed_memory` fixes the threshold so that large arrays are mapped and
unmapped on their own, and the heap's free top is returned past 1 MiB. A no-op where the C library is not
glibc."""

from __future__ import annotations

import ctypes
import ctypes.util

#: glibc's mallopt parameters (malloc.h).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

#: bytes: allocations from this size on get their own mapping (glibc's initial default, kept fixed).
MMAP_THRESHOLD = 4 << 20
#: bytes of free heap top kept before it is returned to the system.
TRIM_THRESHOLD = 1 << 20


def return_freed_memory() -> bool:
    """Fix glibc's mmap and trim thresholds for this process (see the module docstring); False where
    that is not possible (not glibc)."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
