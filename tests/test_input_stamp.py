"""The input's stamp (size + SHA-256) computed in a thread beside the read equals the direct one, for a file and
a bag folder, and hands back the error of an input it cannot read."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from fto_fmi.analysis.store import input_stamp, input_stamp_in_thread


def test_the_stamp_in_a_thread_is_the_stamp(tmp_path: Path) -> None:
    log = tmp_path / "a.mcap"
    data = bytes(range(256)) * 9000  # > one hash block
    log.write_bytes(data)
    stamp = input_stamp_in_thread(str(log))()
    assert stamp == input_stamp(str(log))
    assert (stamp.size, stamp.checksum) == (len(data), f"sha256:{hashlib.sha256(data).hexdigest()}")
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    (bag / "bag_0.db3").write_bytes(data)
    assert input_stamp_in_thread(str(bag))() == input_stamp(str(bag))


def test_the_error_of_an_unreadable_input_reaches_the_caller(tmp_path: Path) -> None:
    stamp = input_stamp_in_thread(str(tmp_path / "missing.mcap"))
    with pytest.raises(FileNotFoundError):
        stamp()
