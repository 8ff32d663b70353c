"""``estimates.csv`` (and ``estimates.parquet`` when pyarrow is installed): ``t [s]`` and, per observer and
joint, ``<observer>_tau_ext_<joint> [N*m]``, plus the reference ``tau_ext_<joint> [N*m]`` when the log
carries one (N for a prismatic joint). Floats round-trip exactly.

:class:`TableWriter` writes them incrementally (in batches of :data:`TABLE_BATCH` rows): the whole-record
sink hands it the record at once, the chunked analysis (:mod:`fto_fmi.analysis.chunked`) one chunk at a time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..compute import Analysis
    from ..options import AnalyzeOptions
    from . import LogJob

#: Rows per batch when writing estimates.csv / .parquet (bounds the writers' memory; one Parquet row group).
TABLE_BATCH = 1 << 16
CSV_FILE = "estimates.csv"
PARQUET_FILE = "estimates.parquet"


def estimate_columns(t: np.ndarray, joint_names: Sequence[str], units: Mapping[str, str],
                     tau_ext: Mapping[str, np.ndarray], reference: np.ndarray | None) -> dict[str, np.ndarray]:
    """Column name (with unit) → values: ``t [s]``, every estimate [N, n], the reference [N, n] if any (s,
    N·m; N for a prismatic joint, ``units[joint] == "N"``)."""
    unit = {jn: "N" if units.get(jn) == "N" else "N*m" for jn in joint_names}  # prismatic joints: force
    cols: dict[str, np.ndarray] = {"t [s]": t}
    for name, tau in tau_ext.items():
        for j, jn in enumerate(joint_names):
            cols[f"{name}_tau_ext_{jn} [{unit[jn]}]"] = tau[:, j]
    if reference is not None:
        for j, jn in enumerate(joint_names):
            cols[f"tau_ext_{jn} [{unit[jn]}]"] = reference[:, j]
    return cols


def estimates_table(analysis: Analysis) -> dict[str, np.ndarray]:
    """The analysis' columns (:func:`estimate_columns`)."""
    s = analysis.samples
    return estimate_columns(s.t, s.joint_names, analysis.summary.units, analysis.estimates.tau_ext, s.tau_ext_ref)


def _arrow_f64(pa: Any, values: np.ndarray) -> Any:
    """A float64 Arrow array over the values' memory (``pa.array`` would import pandas: +0.6 s)."""
    arr = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), arr.size, [None, pa.py_buffer(arr)])


class TableWriter:
    """estimates.csv (+ .parquet) in ``folder``, written as columns arrive (:meth:`write`), finished by
    :meth:`close` (or a ``with`` block; an error inside it leaves the partial files for the caller's staging
    folder to discard). pyarrow's C++ writers when installed (Parquet: plain encoding, no dictionary — the
    floats are all distinct —, a row group per batch; the CSV and Parquet batches written
    side by side in two threads, the writers release the GIL), else pandas. Parquet: the floats' bytes split
    into streams (BYTE_STREAM_SPLIT) and zstd level 1, no dictionary (the estimates are all distinct): 3x
    cheaper than the default dictionary + snappy pages and 20 % smaller on the benchmark log."""

    def __init__(self, folder: Path, columns: Sequence[str], parquet: bool, csv: bool = True) -> None:
        self.folder = folder
        self.columns = list(columns)
        self.files = [CSV_FILE] if csv or not parquet else []
        self._rows = 0
        self._csv: Any = None
        self._pq: Any = None
        self._pool: Any = None
        try:
            import pyarrow as pa
            import pyarrow.csv as pacsv
        except ImportError:
            self._pa = None
            return
        self._pa = pa
        self._schema = pa.schema([(name, pa.float64()) for name in self.columns])
        if self.files:
            self._csv = pacsv.CSVWriter(str(folder / CSV_FILE), self._schema)
        if parquet:
            from concurrent.futures import ThreadPoolExecutor

            import pyarrow.parquet as pq

            self._pq = pq.ParquetWriter(str(folder / PARQUET_FILE), self._schema, use_dictionary=False,
                                        column_encoding={name: "BYTE_STREAM_SPLIT" for name in self.columns},
                                        compression="zstd", compression_level=1, write_statistics=["t [s]"])
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="fto-parquet")
            self.files.append(PARQUET_FILE)

    def write(self, cols: Mapping[str, np.ndarray]) -> None:
        """Append rows: ``cols`` maps every column name (in order) to its values [m]."""
        if list(cols) != self.columns:
            raise ValueError(f"table writer: columns {list(cols)} are not {self.columns}")
        n = len(next(iter(cols.values())))
        if self._pa is None:
            import pandas as pd

            pd.DataFrame(dict(cols)).to_csv(self.folder / CSV_FILE, index=False, float_format="%.17g",
                                            mode="w" if self._rows == 0 else "a", header=self._rows == 0)
            self._rows += n
            return
        pa = self._pa
        for start in range(0, n, TABLE_BATCH):
            batch = pa.RecordBatch.from_arrays(
                [_arrow_f64(pa, cols[k][start:start + TABLE_BATCH]) for k in self.columns], schema=self._schema)
            done = self._pool.submit(self._pq.write_batch, batch) if self._pq is not None else None
            if self._csv is not None:
                self._csv.write_batch(batch)
            if done is not None:
                done.result()
        self._rows += n

    def close(self) -> list[str]:
        """Finish the files; return their names."""
        if self._pa is None:
            if self._rows == 0:
                import pandas as pd

                pd.DataFrame({k: [] for k in self.columns}).to_csv(self.folder / CSV_FILE, index=False)
            return self.files
        try:
            if self._csv is not None:
                self._csv.close()
            if self._pq is not None:
                self._pq.close()
        finally:
            if self._pool is not None:
                self._pool.shutdown()
            self._pa.default_memory_pool().release_unused()
        return self.files

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        elif self._pool is not None:
            self._pool.shutdown()


def write_tables(cols: dict[str, np.ndarray], folder: Path, parquet: bool, csv: bool = True) -> list[str]:
    """estimates.csv (+ .parquet) of the whole table at once (:class:`TableWriter`); without ``csv`` (and
    with ``parquet`` and pyarrow) the Parquet file only."""
    with TableWriter(folder, list(cols), parquet, csv) as writer:
        writer.write(cols)
    return writer.files


def wanted(options: AnalyzeOptions) -> bool:
    """Always written (the Parquet file only with ``options.parquet`` and pyarrow; the CSV file unless
    ``options.csv`` is off and the Parquet file is written)."""
    return True


def write(analysis: Analysis, folder: Path, job: LogJob) -> list[str]:
    """Write the estimates table(s); return the file names."""
    return write_tables(estimates_table(analysis), folder, job.options.parquet, job.options.csv)
