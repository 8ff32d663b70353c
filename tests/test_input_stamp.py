"""The input's stamp (size + SHA-256) computed in a thread beside the read equals the direct one, for a file and
a bag folder, and hands back the error of an input it cannot read; a URL's stamp is hashed from the local copy
the read opens, never from the store's file object while the read copies it (``memory://`` hands every opener
the same object: a concurrent hash once left the copy empty)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import fsspec
import pytest

from fto_fmi.analysis.store import input_stamp, input_stamp_in_thread, local_input


def test_the_stamp_in_a_thread_is_the_stamp(tmp_path: Path) -> None:
    log = tmp_path / "a.mcap"
    data = bytes(range(256)) * 9000  # > one hash block
    log.write_bytes(data)
    stamp = input_stamp_in_thread(str(log), log)()
    assert stamp == input_stamp(str(log))
    assert (stamp.size, stamp.checksum) == (len(data), f"sha256:{hashlib.sha256(data).hexdigest()}")
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    (bag / "bag_0.db3").write_bytes(data)
    assert input_stamp_in_thread(str(bag), bag)() == input_stamp(str(bag))


def test_the_error_of_an_unreadable_input_reaches_the_caller(tmp_path: Path) -> None:
    stamp = input_stamp_in_thread(str(tmp_path / "missing.mcap"), tmp_path / "missing.mcap")
    with pytest.raises(FileNotFoundError):
        stamp()


def test_a_url_is_hashed_from_its_local_copy_not_from_the_store(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    fs = fsspec.filesystem("memory")
    data = bytes(range(256)) * 9000
    fs.pipe_file("/stamp-test/a.csv", data)
    try:
        url = "memory://stamp-test/a.csv"
        direct = input_stamp(url)
        assert (direct.size, direct.checksum) == (len(data), f"sha256:{hashlib.sha256(data).hexdigest()}")
        with local_input(url) as copy:
            monkeypatch.setattr(type(fs), "open", lambda *a, **k: pytest.fail("the store was read again"))
            assert input_stamp_in_thread(url, copy)() == direct
            assert copy.read_bytes() == data
    finally:
        fs.rm("/stamp-test", recursive=True)
