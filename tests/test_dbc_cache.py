"""fto_fmi.can.dbc.load_dbc parses a DBC once for the same file names and bytes; changed bytes parse anew."""

from __future__ import annotations

from pathlib import Path

import pytest

from fto_fmi.can.dbc import default_dbc_path, load_dbc
from fto_fmi.errors import LogError

ONE = 'VERSION ""\nBU_: A\nBO_ 9 MINE: 8 A\n SG_ x : 0|8@1+ (1,0) [0|255] "" A\n'


def test_the_same_files_give_the_same_database_and_changed_bytes_a_new_one(tmp_path: Path) -> None:
    path = tmp_path / "mine.dbc"
    path.write_text(ONE)
    first = load_dbc(path)
    assert load_dbc(path) is first and first.get_message_by_name("MINE").frame_id == 9
    path.write_text(ONE.replace("BO_ 9 MINE", "BO_ 10 MINE"))
    second = load_dbc(path)
    assert second is not first and second.get_message_by_name("MINE").frame_id == 10
    assert load_dbc() is load_dbc(default_dbc_path())  # the packaged DBC by default, under its own name
    both = load_dbc(default_dbc_path(), [path])  # another set of files: another database
    assert both is not load_dbc() and both.get_message_by_name("MINE").frame_id == 10


def test_a_bad_or_missing_file_is_still_an_error_every_time(tmp_path: Path) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ this is not a DBC\n")
    for _ in range(2):
        with pytest.raises(LogError, match="bad.dbc: not a readable DBC"):
            load_dbc(bad)
        with pytest.raises(LogError, match="gone.dbc: DBC file not found"):
            load_dbc(tmp_path / "gone.dbc")
