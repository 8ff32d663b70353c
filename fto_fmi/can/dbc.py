"""DBC loading and message look-up that keeps standard (11-bit) and extended (29-bit) IDs apart.

A frame is identified by its ID *and* its kind: ``0x101`` standard and ``0x101`` extended are different
frames (cantools' ``get_message_by_frame_id`` ignores the kind; :func:`message_for_frame` does not).
Node-addressed protocols (ODrive CANSimple ``id = node << 5 | cmd``, CANopen ``COB-ID = base + node``)
list a message once in their DBC; :func:`node_frame_id` gives its ID at another node.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import cantools

from ..errors import LogError

Database = Any  # cantools.database.can.Database (cantools ships no stubs for it)

#: Largest standard / extended frame ID.
MAX_STANDARD_ID = 0x7FF
MAX_EXTENDED_ID = 0x1FFFFFFF


def default_dbc_path() -> Path:
    """Path of the packaged DBC of the simulated arm (``fto_fmi/data/arm.dbc``)."""
    return Path(str(resources.files("fto_fmi").joinpath("data", "arm.dbc")))


#: Databases parsed by :func:`load_dbc`, by the names and SHA-256 of their files' bytes (most recent last).
_PARSED: OrderedDict[tuple[tuple[str, bytes], ...], Database] = OrderedDict()
_PARSED_MAX = 16


def load_dbc(path: str | Path | None = None, extra: Sequence[str | Path] = ()) -> Database:
    """The cantools database of ``path`` (default: the packaged arm DBC) plus the messages of the ``extra``
    DBC files (e.g. a protocol's DBC unedited plus your own sensor frames); a bad file is a LogError naming
    it, and so is a message that two files both define.

    Files with the same names and bytes as an earlier call give that call's database (parsing a DBC costs
    ~20 ms, a log's read and ``info`` each load one): the same object, read-only for every user."""
    paths = [default_dbc_path() if path is None else Path(path), *(Path(p) for p in extra)]
    try:
        key: tuple[tuple[str, bytes], ...] | None = tuple(
            (str(p), hashlib.sha256(p.read_bytes()).digest()) for p in paths)
    except OSError:  # a missing or unreadable file: the parse below says which
        key = None
    if key is not None and key in _PARSED:
        _PARSED.move_to_end(key)
        return _PARSED[key]
    db = _parse(paths)
    if key is not None:
        _PARSED[key] = db
        while len(_PARSED) > _PARSED_MAX:
            _PARSED.popitem(last=False)
    return db


def _parse(paths: Sequence[Path]) -> Database:
    """The first DBC of ``paths`` parsed, the others' messages added (see :func:`load_dbc`)."""
    db: Database = None
    for p in paths:
        try:
            if db is None:
                db = cantools.database.load_file(str(p), database_format="dbc", strict=True)
            else:
                before = {(m.frame_id, bool(m.is_extended_frame)) for m in db.messages}
                names = {m.name for m in db.messages}
                more: Database = cantools.database.load_file(str(p), database_format="dbc", strict=True)
                clash = [m.name for m in more.messages if m.name in names
                         or (m.frame_id, bool(m.is_extended_frame)) in before]
                if clash:
                    raise LogError(f"{p}: message(s) {clash} clash with {paths[0]} (same name or ID); rename or "
                                   "renumber them")
                db.add_dbc_file(str(p))
        except LogError:
            raise
        except FileNotFoundError:
            raise LogError(f"{p}: DBC file not found; pass an existing .dbc file") from None
        except Exception as exc:  # noqa: BLE001 - cantools raises a zoo of parse errors
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise LogError(f"{p}: not a readable DBC ({first}); check the file") from None
        if not db.messages:
            raise LogError(f"{p}: DBC defines no messages; check the file")
    return db


def frame_key(frame_id: int, extended: bool) -> tuple[int, bool]:
    """The identity of a frame on the bus: (ID, extended?)."""
    return int(frame_id), bool(extended)


def show_id(frame_id: int, extended: bool) -> str:
    """``0x101`` for a standard ID, ``0x00000101x`` for an extended one (candump's 8-digit form + x)."""
    return f"0x{frame_id:08X}x" if extended else f"0x{frame_id:03X}"


def message_index(db: Database) -> dict[tuple[int, bool], Any]:
    """(ID, extended?) → cantools message for every message of ``db``."""
    return {frame_key(m.frame_id, m.is_extended_frame): m for m in db.messages}


def message_for_frame(db: Database, frame_id: int, extended: bool) -> Any | None:
    """The message of ``db`` for a frame of this ID and kind, or None (an extended 0x101 never matches a
    standard 0x101 message)."""
    for m in db.messages:
        if m.frame_id == frame_id and bool(m.is_extended_frame) == bool(extended):
            return m
    return None


def find_message(db: Database, message: str | int, extended: bool | None = None) -> Any | None:
    """The cantools message for a name or frame ID (for an ID, ``extended`` picks the kind; None: either,
    when only one kind has it), or None."""
    if isinstance(message, str):
        try:
            return db.get_message_by_name(message)
        except KeyError:
            return None
    hits = [m for m in db.messages if m.frame_id == message
            and (extended is None or bool(m.is_extended_frame) == bool(extended))]
    return hits[0] if len(hits) == 1 else None


def node_frame_id(base_id: int, node: int | None, node_shift: int, id_offset: int) -> int:
    """A node-addressed message's ID: ``base_id + (node << node_shift) + id_offset`` (``node`` None: 0).

    ODrive CANSimple: DBC at node 0 (``base_id`` = cmd), ``node_shift`` 5; CANopen: ``base_id`` = the
    function code's COB-ID base (e.g. 0x180 for TPDO1), ``node_shift`` 0.
    """
    return int(base_id) + ((int(node) if node is not None else 0) << int(node_shift)) + int(id_offset)
