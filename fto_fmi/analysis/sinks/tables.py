"""``estimates.csv`` (and ``estimates.parquet`` when pyarrow is installed): ``t [s]`` and, per observer and
joint, ``<observer>_tau_ext_<joint> [N*m]``, plus the reference ``tau_ext_<joint> [N*m]`` when the log
carries one (N for a prismatic joint). Floats round-trip exactly (CSV: shortest round-trip text).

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
#: zstd level of estimates.parquet's pages: -1 takes ~20 % fewer instructions than level 1 for the Parquet
#: file (callgrind, 200 000 rows × 9 columns of noisy random walks) and gives the same size on the benchmark
#: log (19.2 MB; level -3: 19.4 MB).
PARQUET_ZSTD_LEVEL = -1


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


def _parquet_writer(path: Path, columns: Sequence[str]) -> Any:
    """A pyarrow ParquetWriter of float64 ``columns``, or None without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    schema = pa.schema([(name, pa.float64()) for name in columns])
    return pq.ParquetWriter(str(path), schema, use_dictionary=False,
                            column_encoding={name: "BYTE_STREAM_SPLIT" for name in columns},
                            compression="zstd", compression_level=PARQUET_ZSTD_LEVEL,
                            write_statistics=list(columns[:1]))


class TableWriter:
    """estimates.csv (+ .parquet) in ``folder``, written as columns arrive (:meth:`write`), finished by
    :meth:`close` (or a ``with`` block; an error inside it leaves the partial files for the caller's staging
    folder to discard).

    CSV: :mod:`fto_fmi.analysis.sinks.csv_text` (orjson's float text), every float as the shortest text that
    parses back to the same float64 (``nan``, ``inf``, ``-inf``, ``-0.0`` as such): ~5x cheaper than
    pyarrow's CSV writer on the benchmark log. The whole-record sink and the chunked analysis both write
    through this class, so their CSV text is the same byte for byte. Parquet (with pyarrow installed):
    plain encoding, no dictionary — the floats are all distinct —, the floats' bytes split into streams
    (BYTE_STREAM_SPLIT), zstd level -1 (:data:`PARQUET_ZSTD_LEVEL`), a row group per batch, written in a
    second thread beside the CSV text (both writers release the GIL): 3x cheaper than the default
    dictionary + snappy pages and 20 % smaller on the benchmark log."""

    def __init__(self, folder: Path, columns: Sequence[str], parquet: bool, csv: bool = True) -> None:
        from .csv_text import CsvText

        self.folder = folder
        self.columns = list(columns)
        self._pq: Any = _parquet_writer(folder / PARQUET_FILE, self.columns) if parquet else None
        self._pool: Any = None
        self._csv: CsvText | None = None
        self.files: list[str] = []
        if csv or self._pq is None:  # without pyarrow the CSV file is written even if only Parquet was asked
            self._csv = CsvText(folder / CSV_FILE, self.columns)
            self.files.append(CSV_FILE)
        if self._pq is not None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="fto-parquet")
            self.files.append(PARQUET_FILE)

    def write(self, cols: Mapping[str, np.ndarray]) -> None:
        """Append rows: ``cols`` maps every column name (in order) to its values [m]."""
        if list(cols) != self.columns:
            raise ValueError(f"table writer: columns {list(cols)} are not {self.columns}")
        n = len(next(iter(cols.values())))
        for start in range(0, n, TABLE_BATCH):
            batch = [cols[k][start:start + TABLE_BATCH] for k in self.columns]  # views (copied by each writer)
            done = self._pool.submit(self._write_parquet, batch) if self._pq is not None else None
            if self._csv is not None:
                self._csv.write(batch)
            if done is not None:
                done.result()

    def _write_parquet(self, batch: Sequence[np.ndarray]) -> None:
        import pyarrow as pa

        self._pq.write_batch(pa.RecordBatch.from_arrays([_arrow_f64(pa, a) for a in batch],
                                                        schema=self._pq.schema))

    def close(self) -> list[str]:
        """Finish the files; return their names."""
        try:
            if self._csv is not None:
                self._csv.close()
            if self._pq is not None:
                self._pq.close()
        finally:
            self._shutdown()
        return self.files

    def _shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
        if self._pq is not None:
            import pyarrow as pa

            pa.default_memory_pool().release_unused()

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
            return
        try:
            if self._csv is not None:
                self._csv.close()
        finally:
            self._shutdown()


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
