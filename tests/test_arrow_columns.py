"""The fleet tables' Arrow columns built from buffers equal pyarrow's own ``pyarrow.array`` of the same values,
nulls included, and building them (and the fleet tables) does not import pandas."""

from __future__ import annotations

import subprocess
import sys

import pytest

pa = pytest.importorskip("pyarrow")

from fto_fmi.analysis.arrow_columns import column, table  # noqa: E402

CASES = [
    (pa.float64(), [1.5, None, -0.0, float("inf"), 1e-300, float("nan")]),
    (pa.int64(), [3, None, -(2**62), 0]),
    (pa.bool_(), [True, None, False, True, True, False, True, False, True]),
    (pa.string(), ["joint1", None, "", "Gelenk-ä€", "robot-07"]),
    (pa.string(), []),
    (pa.float64(), []),
]


@pytest.mark.parametrize(("type_", "values"), CASES, ids=lambda v: str(v)[:20])
def test_a_column_equals_pyarrows_own_array(type_, values) -> None:
    ours = column(pa, values, type_)
    ours.validate(full=True)
    ref = pa.array(values, type=type_)
    assert ours.type == ref.type and len(ours) == len(ref) and ours.null_count == ref.null_count
    # NaN != NaN: compare as Python objects, NaN by its repr
    assert [repr(v) for v in ours.to_pylist()] == [repr(v) for v in ref.to_pylist()]


def test_an_unsupported_type_is_refused() -> None:
    with pytest.raises(TypeError, match="no column of Arrow type"):
        column(pa, [1], pa.int8())


def test_a_table_has_the_schema() -> None:
    schema = pa.schema([("log", pa.string()), ("n", pa.int64()), ("x", pa.float64())])
    t = table(pa, {"log": ["a", "b"], "n": [1, None], "x": [0.5, 2.0]}, schema)
    assert t.schema.equals(schema) and t.to_pylist() == [{"log": "a", "n": 1, "x": 0.5},
                                                          {"log": "b", "n": None, "x": 2.0}]


def test_writing_the_fleet_tables_does_not_import_pandas(tmp_path) -> None:
    """pyarrow.array would import pandas (~0.6 s of CPU): the fleet outputs of a batch must not."""
    code = f"""
import sys
from fto_fmi.analysis.arrow_columns import table
from fto_fmi.analysis.fleet import _fleet_schema, _parquet_bytes, events_rows, fleet_rows
from fto_fmi.analysis.store import OutputRoot
import pyarrow as pa
_parquet_bytes(table(pa, fleet_rows([]), _fleet_schema(pa)))
_parquet_bytes(events_rows(OutputRoot({str(tmp_path)!r}), []))
print("pandas" in sys.modules, "pyarrow.compute" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["False", "False"], out.stdout + out.stderr
