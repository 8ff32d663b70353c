"""Atomic file output: write to a temporary name beside the target, rename on success, remove on error."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import LogError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s directory; on normal exit it is renamed to ``path``, on an
    exception it is deleted (so no half-written file is ever left under the final name)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise LogError(f"{path}: directory {path.parent} does not exist; create it first")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
