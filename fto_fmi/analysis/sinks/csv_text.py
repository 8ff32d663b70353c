"""CSV text of float64 columns, appended batch by batch to one file; the floats' text by orjson.

Every float is written as the shortest decimal text that parses back to the same float64 (orjson's
float formatting: ``0.1``, ``2.0``, ``-0.0``, ``1e-7``, ``5e-324``, ``1.7976931348623157e+308``), so a
reader that parses correctly rounded (Python's ``float``, pandas, NumPy, pyarrow) gets the written values
back exactly; NaN, +∞ and −∞ are written ``nan``, ``inf`` and ``-inf``. Lines end in ``\\n``; the header is
the column names, quoted only where CSV needs it (Python's :mod:`csv` minimal quoting).

How: a batch [m rows, k columns] is serialised row after row by ``orjson.dumps`` as one flat JSON array
(its NumPy serialisation: no Python float per value, ~10x cheaper than ``repr``); JSON has no NaN or
infinity (orjson writes ``null`` there, and ``null`` is in no number's text), so each ``null`` is
replaced, in order, by the text of the non-finite value it stands for; then every k-th comma (no
number's text has one) becomes the line break — one vectorised pass, the text's length unchanged.
One writer for every path that writes ``estimates.csv`` (the whole record at once, or the chunked
analysis chunk by chunk): the text does not depend on where batches begin or end.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import numpy as np

#: The text of a non-finite value: NaN, +inf, -inf.
NON_FINITE = (b"nan", b"inf", b"-inf")
COMMA, NEWLINE = ord(","), ord("\n")
#: Rows serialised at once: the text of a block and its working copies (~5x the block's 8·k bytes per
#: row, ~2.5 MB for 9 columns) stay small beside the analysis, at no measurable cost per row.
ROWS = 1 << 13


def header_line(columns: Sequence[str]) -> bytes:
    """The CSV header (UTF-8, ``\\n``-terminated), names quoted only where CSV needs it."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow(columns)
    return out.getvalue().encode("utf-8")


def rows_text(block: np.ndarray) -> bytes:
    """The CSV lines (``\\n``-terminated) of ``block`` [m, k] float64, one line per row."""
    return bytes(_rows(np.ascontiguousarray(block, dtype=np.float64)))


def _rows(block: np.ndarray) -> memoryview | bytes:
    """The CSV lines of a C-contiguous float64 ``block`` [m, k] (a view of uint8 text, or bytes)."""
    import orjson

    if block.ndim != 2:
        raise ValueError(f"CSV rows: need a 2-D block, got shape {block.shape}")
    m, k = block.shape
    if m == 0:
        return b""
    if k == 0:
        return b"\n" * m
    flat = block.reshape(-1)
    body = orjson.dumps(flat, option=orjson.OPT_SERIALIZE_NUMPY)  # b"[a,b,c,d]", row after row
    bad = ~np.isfinite(flat)
    if bad.any():
        values = flat[bad]  # in the order of the nulls in the text
        kinds = np.where(np.isnan(values), 0, np.where(values > 0, 1, 2)).tolist()
        pieces = body.split(b"null")
        if len(pieces) != len(kinds) + 1:  # pragma: no cover - orjson writes null for non-finite floats only
            raise RuntimeError("CSV rows: orjson's text has not one null per non-finite value")
        out = [pieces[0]]
        for kind, piece in zip(kinds, pieces[1:], strict=True):
            out += (NON_FINITE[kind], piece)
        body = b"".join(out)
    text = np.frombuffer(body, dtype=np.uint8)[1:].copy()  # without "[", "]" becomes the last "\n"
    commas = np.flatnonzero(text == COMMA)
    if commas.size != m * k - 1:  # pragma: no cover - a number's text has no comma
        raise RuntimeError("CSV rows: orjson's text has not one comma between values")
    text[commas[k - 1::k]] = NEWLINE  # the comma after each row's last value
    text[-1] = NEWLINE
    return text.data  # (a memoryview of the uint8 text)


class CsvText:
    """``path`` opened for writing; :meth:`write` appends rows (the header before the first), :meth:`close`
    finishes it (the header alone if no row came)."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        self.columns = list(columns)
        if not self.columns:
            raise ValueError("CSV writer: no columns")
        self._fh: IO[bytes] | None = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._fh.write(header_line(self.columns))
        self._block = np.empty((ROWS, len(self.columns)), dtype=np.float64)

    def write(self, batch: Sequence[np.ndarray]) -> None:
        """Append the rows of ``batch``: one float64 array [m] per column, in the columns' order."""
        if self._fh is None:
            raise ValueError("CSV writer: write after close")
        if len(batch) != len(self.columns):
            raise ValueError(f"CSV writer: {len(batch)} arrays for {len(self.columns)} columns")
        m = len(batch[0])
        if any(len(a) != m for a in batch):
            raise ValueError(f"CSV writer: columns of different lengths {[len(a) for a in batch]}")
        for start in range(0, m, ROWS):
            stop = min(start + ROWS, m)
            block = self._block[:stop - start]  # reused: no fresh pages per block
            for j, values in enumerate(batch):
                block[:, j] = values[start:stop]
            self._fh.write(_rows(block))

    def close(self) -> None:
        """Close the file (again: nothing)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
