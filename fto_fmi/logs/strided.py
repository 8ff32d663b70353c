"""Fields of records that lie evenly spaced in a byte buffer (a decompressed MCAP chunk), read through
strided NumPy views instead of a fancy-index gather per byte.

A recorder writes a chunk's messages of one channel in runs: equal record lengths, one after the other
or interleaved with another channel's. :func:`even_runs` splits increasing record offsets into such
runs; :func:`strided` views one field (any dtype, unaligned allowed) of every record of a run, so a
comparison or a copy out of it is one vectorised operation per run and field.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

#: Records changing spacing more often than once per this many are "irregular": gather them instead.
RUN_MIN = 8


def even_runs(starts: np.ndarray) -> list[tuple[int, int, int]] | None:
    """``starts`` [B] (increasing byte offsets) as evenly spaced runs: (first index, count, stride in
    bytes) in order, covering every index once; None when there are more than B / :data:`RUN_MIN` runs
    (an irregular layout, better gathered)."""
    n = int(starts.size)
    if n <= 2:
        return [(0, n, int(starts[1] - starts[0]) if n == 2 else 0)] if n else []
    d = np.diff(starts)
    change = np.flatnonzero(d[1:] != d[:-1]) + 1  # d[k] differs from d[k - 1]
    if change.size > n // RUN_MIN:
        return None
    out: list[tuple[int, int, int]] = []
    i = 0
    for b in [*change.tolist(), n - 1]:
        if b <= i:  # the spacing starting here was the gap before this run's first record
            continue
        out.append((i, b - i + 1, int(d[i])))  # records i..b: d[i .. b-1] are equal
        i = b + 1
    if i < n:
        out.append((i, n - i, int(d[i]) if i < n - 1 else 0))
    return out


def strided(buf: np.ndarray, offset: int, count: int, stride: int, dtype: str | np.dtype,
            width: int | None = None) -> np.ndarray:
    """A read-only view of ``count`` items of ``dtype`` at bytes ``offset``, ``offset + stride``, … of
    ``buf`` (``width``: that many consecutive items per record, a [count, width] view)."""
    itemsize = np.dtype(dtype).itemsize
    if width is None:
        return np.ndarray((count,), dtype=dtype, buffer=buf, offset=offset, strides=(stride,))
    return np.ndarray((count, width), dtype=dtype, buffer=buf, offset=offset, strides=(stride, itemsize))


def gather(buf: np.ndarray, starts: np.ndarray, offset: int, dtype: str | np.dtype,
           runs: list[tuple[int, int, int]] | None | Literal[True] = True) -> np.ndarray:
    """The ``dtype`` item at byte ``starts + offset`` of ``buf`` for every record (a copy, native byte
    order): strided views per even run, or a byte gather when the records are irregular. ``runs``:
    ``even_runs(starts)`` if the caller has it (None: irregular), True to compute it here."""
    dt = np.dtype(dtype)
    out = np.empty(starts.size, dtype=dt.newbyteorder("="))
    if runs is True:
        runs = even_runs(starts)
    if runs is None:
        raw = buf[(starts + offset)[:, None] + np.arange(dt.itemsize)]
        out[:] = np.ascontiguousarray(raw).view(dt).reshape(-1)
        return out
    for first, count, stride in runs:
        out[first:first + count] = strided(buf, int(starts[first]) + offset, count, stride, dt)
    return out


__all__ = ["RUN_MIN", "even_runs", "gather", "strided"]
