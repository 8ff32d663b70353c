"""Arrow arrays from Python values without importing pandas.

``pyarrow.array`` looks for pandas on every call and imports it when installed (0.55–0.65 s of CPU here, more
than writing the fleet tables); these build the few column types the fleet tables need straight from
their buffers (``pyarrow.Array.from_buffers``), with None as null.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def _validity(pa: Any, values: Sequence[object]) -> tuple[Any, np.ndarray]:
    """(the validity bitmap buffer, or None when nothing is null; the mask of the values that are not None)."""
    valid = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    if valid.all():
        return None, valid
    return pa.py_buffer(np.packbits(valid, bitorder="little")), valid


def column(pa: Any, values: Sequence[object], type_: Any) -> Any:
    """An Arrow array of ``type_`` (float64, int64, bool or string) holding ``values`` (None: null)."""
    n = len(values)
    bitmap, valid = _validity(pa, values)
    if type_ == pa.string():
        encoded = [str(v).encode("utf-8") if ok else b"" for v, ok in zip(values, valid, strict=True)]
        offsets = np.zeros(n + 1, dtype=np.int32)
        np.cumsum([len(b) for b in encoded], out=offsets[1:])
        return pa.Array.from_buffers(type_, n, [bitmap, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))])
    if type_ == pa.bool_():
        bits = np.packbits(np.fromiter((bool(v) for v in values), dtype=bool, count=n), bitorder="little")
        return pa.Array.from_buffers(type_, n, [bitmap, pa.py_buffer(bits)])
    dtype = {pa.float64(): np.float64, pa.int64(): np.int64}.get(type_)
    if dtype is None:
        raise TypeError(f"no column of Arrow type {type_}")
    data = np.fromiter((v if ok else 0 for v, ok in zip(values, valid, strict=True)), dtype=dtype, count=n)
    return pa.Array.from_buffers(type_, n, [bitmap, pa.py_buffer(data)])


def table(pa: Any, columns: Mapping[str, Sequence[object]], schema: Any) -> Any:
    """An Arrow table of ``schema`` from column name → values (every schema field present)."""
    return pa.Table.from_arrays([column(pa, columns[f.name], f.type) for f in schema], schema=schema)
