"""estimates.csv text (fto_fmi.analysis.sinks.csv_text, via TableWriter): every float64 written parses back
to the same float64 bit pattern (NaN to a NaN), with Python's correctly rounded ``float`` and with two
independent CSV readers (pyarrow's, pandas'); the text does not depend on where batches begin or end; the
header is quoted only where CSV needs it; bad calls are one-line errors.

Values are generated and parsed on this machine by exact algorithms (shortest round-trip formatting,
correctly rounded parsing; no SIMD arithmetic), so comparing bit patterns is sound here.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.analysis.sinks.csv_text import CsvText, header_line, rows_text
from fto_fmi.analysis.sinks.tables import CSV_FILE, PARQUET_FILE, TableWriter, write_tables

#: Values whose text is easy to get wrong: zeros of both signs, non-finite, the extremes of the exponent
#: range (largest, smallest normal, subnormals), the boundaries where a shortest text switches between
#: positional and exponent form, and values needing all 17 significant digits.
SPECIAL = np.array([
    0.0, -0.0, np.nan, np.inf, -np.inf, 1.7976931348623157e308, -1.7976931348623157e308,
    2.2250738585072014e-308, 2.225073858507201e-308, 5e-324, -5e-324, 1e-300, 1e300, 1e-7, 1e-5, 1e-4,
    0.1, 0.2, 0.30000000000000004, 1 / 3, 2 / 3, 1e15, 1e16, 1e17, 123456789012345678.0, 9007199254740993.0,
    4.35, 0.001, 1.0, -1.0, 2.5, 1e22, 1e23, 5e-310, 123.456, -2.5e-10, np.pi, -np.e, 2.0 ** -1074 * 3,
])


def _bits(values: np.ndarray) -> np.ndarray:
    """The float64 bit patterns, every NaN as one pattern (a NaN's payload is no number to keep)."""
    v = np.where(np.isnan(values), np.nan, values)
    return v.view(np.uint64)


def _random_floats(n: int, seed: int) -> np.ndarray:
    """n float64 of random bit patterns (every exponent and mantissa, some NaN and infinities)."""
    bits = np.random.default_rng(seed).integers(0, 2**64, size=n, dtype=np.uint64)
    return bits.view(np.float64)


def _parse(text: bytes, k: int) -> np.ndarray:
    """The CSV rows' fields through Python's float, [m, k]."""
    lines = text.decode("ascii").split("\n")
    assert lines[-1] == ""  # every line ends in \n
    rows = [line.split(",") for line in lines[:-1]]
    assert all(len(r) == k for r in rows)
    return np.array([[float(x) for x in r] for r in rows], dtype=np.float64).reshape(len(rows), k)


@pytest.mark.parametrize("k", [1, 3, 9])
def test_rows_round_trip_every_bit_pattern(k: int) -> None:
    values = np.concatenate([SPECIAL, _random_floats(30_000 - SPECIAL.size, k)])
    values = values[: values.size // k * k].reshape(-1, k)
    back = _parse(rows_text(values), k)
    assert np.array_equal(_bits(back), _bits(values))
    finite = ~np.isnan(values)  # (a NaN's sign is no number either: written "nan")
    assert np.array_equal(np.signbit(back[finite]), np.signbit(values[finite]))  # -0.0, -inf keep their sign


def test_rows_text_of_special_values() -> None:
    """The text itself: ``nan``/``inf``/``-inf`` (this module's), ``-0.0`` signed, and these finite values
    parse back and are no longer than Python's shortest repr (orjson's style may differ from repr's in
    the exponent form, e.g. ``1e-7`` for ``1e-07``, so the text is not pinned)."""
    block = np.array([[0.0, -0.0, np.nan], [np.inf, -np.inf, 5e-324], [0.1, 1e16, 1e-7]])
    lines = rows_text(block).split(b"\n")
    assert lines[-1] == b"" and len(lines) == 4
    fields = [line.split(b",") for line in lines[:-1]]
    assert [f[2] for f in fields[:1]] == [b"nan"] and fields[1][:2] == [b"inf", b"-inf"]
    assert fields[0][1].startswith(b"-") and float(fields[0][1]) == 0.0
    for row, values in zip(fields, block.tolist(), strict=True):
        for text, value in zip(row, values, strict=True):
            if np.isfinite(value):
                assert float(text) == value and len(text) <= len(repr(value)), (text, value)
    assert rows_text(np.zeros((0, 3))) == b""
    assert rows_text(np.array([[np.nan], [-np.inf]])) == b"nan\n-inf\n"


def _per_value_text(values: np.ndarray) -> bytes:
    """The CSV lines of ``values`` [m, k] built value by value: orjson's text of each Python float, ``nan``,
    ``inf``, ``-inf``, commas, line breaks (the text the writer had before its batched row breaks)."""
    import orjson

    def text(x: float) -> bytes:
        if x != x:
            return b"nan"
        if abs(x) == float("inf"):
            return b"inf" if x > 0 else b"-inf"
        return orjson.dumps(x)
    return b"".join(b",".join(text(x) for x in row) + b"\n" for row in values.tolist())


@pytest.mark.parametrize("k", [1, 2, 9])
def test_rows_text_is_the_per_value_text(k: int) -> None:
    """Byte for byte the value-by-value text (so the file's bytes are those of the writer before): hostile
    values (SPECIAL, random bit patterns, integer-valued floats, runs of NaN at row starts and ends)."""
    ints = np.array([0.0, 1.0, -2.0, 1e15, 2.0 ** 53, -(2.0 ** 60), 100.0, 1e21, 1e22])
    values = np.concatenate([SPECIAL, ints, _random_floats(6_000, 40 + k), np.full(2 * k, np.nan)])
    values = values[: values.size // k * k].reshape(-1, k)
    values[::7, 0] = np.nan
    values[::5, -1] = -np.inf
    assert rows_text(values) == _per_value_text(values)
    assert rows_text(values[:1]) == _per_value_text(values[:1])


def test_strided_and_non_contiguous_input() -> None:
    base = _random_floats(4000, 7).reshape(1000, 4)
    assert rows_text(base[::2, ::2]) == rows_text(np.ascontiguousarray(base[::2, ::2]))


def test_header_quoted_only_where_needed() -> None:
    names = ["t [s]", "FTO_tau_ext_joint1 [N*m]", 'odd, "name"']
    line = header_line(names)
    assert line == b't [s],FTO_tau_ext_joint1 [N*m],"odd, ""name"""\n'
    assert next(csv.reader(io.StringIO(line.decode()))) == names


def _table(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    est = rng.standard_normal((n, 2)) * 10.0 ** rng.integers(-300, 300, size=(n, 2))
    est[rng.integers(0, n, 20), 0] = np.nan
    est[rng.integers(0, n, 5), 1] = -np.inf
    est[rng.integers(0, n, 5), 1] = -0.0
    return {"t [s]": np.arange(n) / 1000.0, "FTO_tau_ext_a [N*m]": est[:, 0], "FTO_tau_ext_b [N]": est[:, 1],
            "tau_ext_a [N*m]": _random_floats(n, seed + 1)}


def test_table_writer_batches_do_not_change_the_text(tmp_path: Path) -> None:
    """Written at once, or in batches of uneven sizes (as the chunked analysis writes), the bytes are equal."""
    cols = _table(70_001, 3)  # more than one TABLE_BATCH
    whole = tmp_path / "whole"
    whole.mkdir()
    assert write_tables(cols, whole, parquet=False) == [CSV_FILE]
    parts = tmp_path / "parts"
    parts.mkdir()
    cuts = [0, 1, 313, 7000, 7001, 65_536, 70_001]
    with TableWriter(parts, list(cols), parquet=False) as writer:
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            writer.write({k: v[a:b] for k, v in cols.items()})
    assert (whole / CSV_FILE).read_bytes() == (parts / CSV_FILE).read_bytes()


def test_table_writer_csv_read_back_by_independent_readers(tmp_path: Path) -> None:
    pacsv = pytest.importorskip("pyarrow.csv")
    pd = pytest.importorskip("pandas")
    cols = _table(5_000, 11)
    assert write_tables(cols, tmp_path, parquet=True) == [CSV_FILE, PARQUET_FILE]
    by_arrow = pacsv.read_csv(tmp_path / CSV_FILE)
    by_pandas = pd.read_csv(tmp_path / CSV_FILE)
    import pyarrow.parquet as pq

    parquet = pq.read_table(tmp_path / PARQUET_FILE)
    assert by_arrow.column_names == list(cols) == list(by_pandas.columns) == parquet.column_names
    for name, values in cols.items():
        for back in (by_arrow.column(name).to_numpy(), by_pandas[name].to_numpy(), parquet.column(name).to_numpy()):
            assert np.array_equal(_bits(np.asarray(back, dtype=np.float64)), _bits(values)), name


def test_table_writer_empty_table_is_the_header(tmp_path: Path) -> None:
    cols = {"t [s]": np.zeros(0), "x [N*m]": np.zeros(0)}
    write_tables(cols, tmp_path, parquet=False)
    assert (tmp_path / CSV_FILE).read_bytes() == b"t [s],x [N*m]\n"


def test_parquet_only(tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    cols = _table(100, 5)
    assert write_tables(cols, tmp_path, parquet=True, csv=False) == [PARQUET_FILE]
    assert not (tmp_path / CSV_FILE).exists()


def test_csv_writer_refuses_bad_batches(tmp_path: Path) -> None:
    writer = CsvText(tmp_path / "x.csv", ["a", "b"])
    with pytest.raises(ValueError, match=r"^CSV writer: 1 arrays for 2 columns$"):
        writer.write([np.zeros(3)])
    with pytest.raises(ValueError, match=r"^CSV writer: columns of different lengths \[3, 2\]$"):
        writer.write([np.zeros(3), np.zeros(2)])
    writer.close()
    with pytest.raises(ValueError, match=r"^CSV writer: write after close$"):
        writer.write([np.zeros(1), np.zeros(1)])
    assert (tmp_path / "x.csv").read_bytes() == b"a,b\n"
    with pytest.raises(ValueError, match=r"^table writer: columns \['b'\] are not \['a'\]$"):
        TableWriter(tmp_path, ["a"], parquet=False).write({"b": np.zeros(1)})
