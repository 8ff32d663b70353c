"""Gzipped CAN logs read as their plain files do: the same frames with the same (absolute) timestamps, written
by python-can's own writers; names with more than two suffixes open too."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import can
import pytest

from fto_fmi.can.logfile import CanLogFile
from fto_fmi.errors import LogError

T0 = 1_797_500_000.0  # s, an absolute (Unix) time as a logger records it


def _frames() -> list[can.Message]:
    return [can.Message(timestamp=T0 + 0.001 * k, arbitration_id=0x100 + k % 3, is_extended_id=False,
                        data=bytes([k % 256, 1, 2, 3, 4, 5, 6, 7])) for k in range(50)]


def _write(path: Path) -> None:
    writer = {".asc": can.ASCWriter, ".log": can.CanutilsLogWriter, ".trc": can.TRCWriter,
              ".blf": can.BLFWriter}[path.suffix](path)
    for msg in _frames():
        writer.on_message_received(msg)
    writer.stop()


def _read(path: Path) -> list[tuple[float, int, bytes]]:
    return [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in CanLogFile(path).frames()]


@pytest.mark.parametrize("suffix", [".asc", ".log", ".trc", ".blf"])
def test_a_gzipped_log_reads_as_its_plain_file(tmp_path: Path, suffix: str) -> None:
    plain = tmp_path / f"run{suffix}"
    _write(plain)
    packed = tmp_path / f"run.2026-12-17{suffix}.gz"  # three suffixes, as dated names have
    with open(plain, "rb") as src, gzip.open(packed, "wb") as dst:
        shutil.copyfileobj(src, dst)
    frames = _read(plain)
    assert len(frames) == 50
    assert frames[0][0] == pytest.approx(T0, abs=1e-3)  # absolute, not from 0 (python-can's .asc default)
    assert _read(packed) == frames


def test_an_unknown_suffix_is_one_error_line(tmp_path: Path) -> None:
    path = tmp_path / "run.xyz.gz"
    path.write_bytes(gzip.compress(b"nothing"))
    with pytest.raises(LogError, match=r"run\.xyz\.gz: not a CAN log suffix"):
        list(CanLogFile(path).frames())
