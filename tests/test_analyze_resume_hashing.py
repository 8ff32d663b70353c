"""``--resume`` hashes a log's bytes only where an output made with the same options is there to compare
with: a log never analysed before is hashed once (while it is analysed), not once more beforehand; a log
whose output matches is hashed once (the comparison) and not analysed."""

from __future__ import annotations

from pathlib import Path

import pytest
from fleet_support import csv_log_bytes

from fto_fmi.analysis import AnalyzeOptions, analyze_logs, batch, store

OPTS = AnalyzeOptions(observers=("FTO",), plots=False, report=False, overlay=False)


def test_resume_hashes_each_log_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    logs = []
    for k in range(3):
        p = tmp_path / f"log{k}.csv"
        p.write_bytes(csv_log_bytes(k + 1))
        logs.append(p)
    hashed: list[str] = []
    real = store.input_stamp

    def counting(path: str, local: Path | None = None) -> store.InputStamp:
        hashed.append(Path(path).name)
        return real(path, local)

    monkeypatch.setattr(store, "input_stamp", counting)
    monkeypatch.setattr(batch, "input_stamp", counting)
    out = tmp_path / "out"
    first = analyze_logs(logs, out, OPTS, resume=True)  # nothing there yet: each log hashed by its analysis only
    assert first.resumed == [] and sorted(hashed) == ["log0.csv", "log1.csv", "log2.csv"]
    hashed.clear()
    again = analyze_logs(logs, out, OPTS, resume=True)  # all complete: each hashed once, to compare
    assert again.resumed == ["log0", "log1", "log2"] and sorted(hashed) == ["log0.csv", "log1.csv", "log2.csv"]
    hashed.clear()
    logs[1].write_bytes(csv_log_bytes(9) + b"\n")  # another size: redone without a comparison's hash
    mixed = analyze_logs(logs, out, OPTS, resume=True)
    assert mixed.resumed == ["log0", "log2"] and sorted(hashed) == ["log0.csv", "log1.csv", "log2.csv"]
    assert mixed.logs[1].input is not None and mixed.logs[1].input.size == logs[1].stat().st_size
