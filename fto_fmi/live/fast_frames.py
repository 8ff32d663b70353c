"""Protocol frames encoded fast, byte for byte as :mod:`fto_fmi.live.protocol`'s cantools path makes them: the
messages, ranges and constant signals worked out once, each payload packed by integer shifts
(:func:`~fto_fmi.live.frame_packer.shift_packer`) or by cantools' compiled layout where that does not fit,
the frame made by :func:`~fto_fmi.live.messages.new_message`. Used for what goes out every cycle: the arm's
truth and feedback frames (:mod:`fto_fmi.live.arm_cycles`) and the listener's estimate frames."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import can

from ..can.arm import PER_GROUP
from ..errors import ParameterError
from .frame_packer import shift_packer
from .messages import new_message


def _packer(msg: Any) -> Any:
    """``values → payload`` of a plain (not multiplexed, not container) DBC message: what cantools'
    ``encode(values, scaling=True, strict=False)`` does — each signal's own conversion to its raw value, the
    message's compiled bit layouts for both byte orders OR-ed — without its per-call checks and dispatch; the
    message's own ``encode`` for anything else."""
    codec = getattr(msg, "_codecs", None)
    if msg.is_container or not codec or codec.get("multiplexers") or "formats" not in codec:
        return lambda values: msg.encode(values, scaling=True, strict=False)
    signals = [(sig.name, sig.conversion.numeric_scaled_to_raw) for sig in codec["signals"]]
    big, little = codec["formats"].big_endian.pack, codec["formats"].little_endian.pack
    length = int(msg.length)
    from_bytes = int.from_bytes

    def pack(values: dict[str, float]) -> bytes:
        raw = {name: to_raw(values[name]) for name, to_raw in signals}
        return (from_bytes(big(raw), "big") | from_bytes(little(raw), "little")).to_bytes(length, "big")

    return pack


def message_codec(msg: Any, dynamic: Sequence[str], constants: dict[str, float]) -> tuple[int, bool, int, Any]:
    """(frame id, extended, DLC, ``values of dynamic → payload``) of one message: the integer-shift packer
    (:func:`~fto_fmi.live.frame_packer.shift_packer`, checked against cantools when made), or cantools'
    compiled layout (:func:`_packer`) with the values clamped here where that does not fit."""
    pack = shift_packer(msg, dynamic, constants)
    if pack is None:  # cantools' compiled layout, the values clamped here
        limits = [(-math.inf if s.minimum is None else s.minimum, math.inf if s.maximum is None else s.maximum)
                  for s in (next(x for x in msg.signals if x.name == name) for name in dynamic)]
        packed = _packer(msg)

        def pack(values: Sequence[float]) -> bytes:
            row = dict(constants)
            for name, v, (lo, hi) in zip(dynamic, values, limits, strict=True):
                if not math.isfinite(v):
                    raise ParameterError(f"{msg.name}.{name}: value {v} is not finite")
                row[name] = min(max(v, lo), hi)
            return bytes(packed(row))
    return int(msg.frame_id), bool(msg.is_extended_frame), int(msg.length), pack


class GroupedEncoder:
    """The frames of a value per joint grouped :data:`~fto_fmi.can.arm.PER_GROUP` to a message (``names``: the
    messages, ``prefix``: the signals' ``<prefix>_<joint>``, 1-based) for ``n`` joints, slots beyond n sent as
    0: what :func:`~fto_fmi.live.protocol.truth_frames` and :func:`~fto_fmi.live.protocol.estimate_frames`
    give, byte for byte and field for field."""

    def __init__(self, db: Any, names: Sequence[str], prefix: str, n: int) -> None:
        groups = (n + PER_GROUP - 1) // PER_GROUP
        if not 1 <= groups <= len(names):
            raise ParameterError(f"{prefix}: {n} joints do not fit {len(names)} messages of {PER_GROUP}")
        self.n = n
        self.messages = [db.get_message_by_name(name) for name in names[:groups]]
        signals = [[f"{prefix}_{g * PER_GROUP + i + 1}" for i in range(PER_GROUP)] for g in range(groups)]
        self._codecs = [message_codec(msg, signals[g][:max(0, min(PER_GROUP, n - g * PER_GROUP))],
                                      {name: 0.0 for name in signals[g][max(0, n - g * PER_GROUP):]})
                        for g, msg in enumerate(self.messages)]

    def frames(self, t: float, values: Any) -> list[can.Message]:
        """The frames of ``values`` ([n], physical units), stamped ``t`` (s)."""
        d = values.tolist() if hasattr(values, "tolist") else [float(x) for x in values]
        if len(d) != self.n:
            raise ParameterError(f"{self.messages[0].name}: {len(d)} values for {self.n} joints")
        t = float(t)
        n = self.n
        return [new_message(t, frame_id, extended, False, False, None, dlc,
                            bytearray(pack(d[g * PER_GROUP:min(n, (g + 1) * PER_GROUP)])), False, True, False, False)
                for g, (frame_id, extended, dlc, pack) in enumerate(self._codecs)]
