"""Precompiled decode of just the signals a joint map reads (cantools stays the oracle).

cantools decodes every signal of a message through a generic, allocation-heavy path (~10–20 µs a frame);
the cycle assembler needs only a few signals of a few messages. :func:`compile_message` turns a message's
DBC signal definitions into one extractor: the frame's bytes become one integer (``int.from_bytes``, one
per byte order the signals use), and each wanted signal is a shift and a mask of it, then the sign, the
float32 reinterpretation and ``raw · scale + offset`` — the very operations (and rounding) of cantools'
``decode(data, decode_choices=False, scaling=True)``, so both give the same numbers (tested on every frame
of every shipped CAN log and on random payloads: ``tests/test_can_fastdecode.py``).

Bit numbering (DBC): a little-endian (Intel, ``@1``) signal starts at bit ``start`` of the payload read
as one little-endian integer (bit 0 = LSB of byte 0). A big-endian (Motorola, ``@0``) signal gives its
most significant bit as ``start`` in the sawtooth numbering (byte ``start // 8``, bit ``start % 8`` from
the LSB); in the payload read as one big-endian integer of ``8·L`` bits its MSB is bit
``8·L − 1 − (8·(start // 8) + 7 − start % 8)``.

Float signals (``SIG_VALTYPE_`` 1 / 2) are the IEEE float32 / float64 bit pattern of their raw bits.
Multiplexed messages (one multiplexer signal, one level, as the joint maps use them): the extractor
decodes the multiplexer first and then the wanted signals of that value; a multiplexer value the DBC
does not define is the error cantools raises too (:class:`FastDecodeError`). Anything else (nested
multiplexers, a float of another width, a signal outside the payload) is not compiled:
:func:`compile_message` returns None and the caller keeps cantools for that message.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Sequence
from typing import Any

#: An extractor: payload bytes (exactly the message's length) → {signal name: decoded value}.
Extractor = Callable[[bytes], dict[str, float]]

#: float signals by width: the struct that reads their bit pattern (little-endian bytes of the raw value)
_FLOATS = {32: struct.Struct("<f"), 64: struct.Struct("<d")}


class FastDecodeError(ValueError):
    """The payload cannot be decoded (a multiplexer value the DBC does not define)."""


def _conversion(sig: Any) -> Any | None:
    """The conversion cantools applies with ``decode_choices=False`` (choices dropped), or None when it is
    not the linear kind this module reproduces."""
    from cantools.database.conversion import (
        BaseConversion,
        IdentityConversion,
        LinearConversion,
        LinearIntegerConversion,
    )

    conv = BaseConversion.factory(scale=sig.scale, offset=sig.offset, choices=None, is_float=sig.is_float)
    return conv if isinstance(conv, IdentityConversion | LinearConversion | LinearIntegerConversion) else None


class _Field:
    """One compiled signal: where its raw bits lie and how they become a value."""

    __slots__ = ("big", "fmt", "identity", "length", "mask", "name", "offset", "scale", "shift", "signed")

    def __init__(self, sig: Any, length_bytes: int) -> None:
        self.name = str(sig.name)
        self.length = int(sig.length)
        self.big = sig.byte_order == "big_endian"
        start = int(sig.start)
        if self.big:
            msb = 8 * (start // 8) + 7 - start % 8          # MSB-first index of the signal's first bit
            self.shift = 8 * length_bytes - msb - self.length
        else:
            self.shift = start
        if self.shift < 0 or self.shift + self.length > 8 * length_bytes:
            raise ValueError(f"signal {self.name} does not fit the message")
        self.mask = (1 << self.length) - 1
        self.signed = bool(sig.is_signed)
        #: float signals: the IEEE bit pattern of the raw bits (float32 / float64), else None
        self.fmt = (_FLOATS.get(self.length) if sig.is_float else None)
        if sig.is_float and self.fmt is None:
            raise ValueError(f"signal {self.name}: float of {self.length} bits")
        conv = _conversion(sig)
        if conv is None:
            raise ValueError(f"signal {self.name}: conversion {type(sig.conversion).__name__}")
        # as cantools: the raw value unchanged for scale 1 and offset 0, else raw · scale + offset with the
        # conversion's own scale and offset (ints for integer ones)
        self.identity = not hasattr(conv, "scale")
        self.scale = getattr(conv, "scale", 1)
        self.offset = getattr(conv, "offset", 0)

    def expression(self) -> str:
        """Python source of the decoded value from ``lo``/``hi`` (the payload as little-/big-endian ints),
        constants inlined (``repr`` of a float round-trips exactly)."""
        raw = f"(({'hi' if self.big else 'lo'} >> {self.shift}) & {self.mask})"
        if self.fmt is not None:
            raw = f"{'_F' + str(self.length)}({raw}.to_bytes({self.length // 8}, 'little'))[0]"
        elif self.signed:  # two's complement, inline: (raw ^ sign bit) − sign bit (the value _signed gives)
            raw = f"(({raw} ^ {1 << (self.length - 1)}) - {1 << (self.length - 1)})"
        if self.identity:
            return raw
        return f"{raw} * {self.scale!r} + {self.offset!r}"


def _signed(raw: int, length: int) -> int:
    """Two's complement of a ``length``-bit raw value."""
    return raw - (1 << length) if raw >> (length - 1) else raw


_NAMESPACE = {"_F32": _FLOATS[32].unpack, "_F64": _FLOATS[64].unpack, "_signed": _signed}


def _function(fields: Sequence[_Field], use_lo: bool, use_hi: bool, name: str) -> Callable[..., Any]:
    """A generated function ``data → {signal: value}`` of ``fields``: the payload read as one integer per
    byte order used, each field one expression of it."""
    items = ", ".join(f"{f.name!r}: {f.expression()}" for f in fields)
    lines = [f"def {name}(data):"]
    if use_lo:
        lines.append("    lo = int.from_bytes(data, 'little')")
    if use_hi:
        lines.append("    hi = int.from_bytes(data, 'big')")
    lines.append(f"    return {{{items}}}")
    src = "\n".join(lines) + "\n"
    space: dict[str, Any] = dict(_NAMESPACE)
    exec(compile(src, f"<fastdecode {name}>", "exec"), space)  # noqa: S102 - source built from DBC numbers only
    return space[name]


def compile_message(message: Any, wanted: Iterable[str]) -> Extractor | None:
    """An extractor of the signals ``wanted`` (names) of the cantools ``message``, or None when the
    message needs cantools (see the module docstring). The multiplexer signal, if any, is always decoded
    (under its own name), and a wanted signal of another multiplexer value than the payload's is left out."""
    length = int(message.length)
    signals = {s.name: s for s in message.signals}
    names = list(dict.fromkeys(wanted))
    if any(n not in signals for n in names):
        return None
    muxes = [s for s in message.signals if s.is_multiplexer]
    if len(muxes) > 1 or any(s.multiplexer_signal is not None and s.multiplexer_signal != (
            muxes[0].name if muxes else None) for s in message.signals):
        return None
    if muxes and muxes[0].multiplexer_ids:  # a nested multiplexer
        return None
    try:
        chosen = [_Field(signals[n], length) for n in names if not (muxes and n == muxes[0].name)]
        mux = _Field(muxes[0], length) if muxes else None
    except ValueError:
        return None
    use_lo = any(not f.big for f in chosen) or (mux is not None and not mux.big)
    use_hi = any(f.big for f in chosen) or (mux is not None and mux.big)
    if mux is None:
        return _function(chosen, use_lo, use_hi, "extract")
    # multiplexed: per multiplexer value, the wanted signals present under it
    defined: set[int] = set()
    for s in message.signals:
        defined.update(int(v) for v in (s.multiplexer_ids or ()))
    by_value = {v: _function([mux] + [f for f in chosen if not signals[f.name].multiplexer_ids
                                      or v in signals[f.name].multiplexer_ids], use_lo, use_hi, f"extract_{v}")
                for v in defined}
    select = _function([mux], use_lo, use_hi, "select")
    mux_name = mux.name

    def multiplexed(data: bytes) -> dict[str, float]:
        m = select(data)[mux_name]
        fn = by_value.get(int(m))
        if fn is None:
            raise FastDecodeError(f"{message.name}: multiplexer {mux_name} = {m} is not defined in the DBC")
        return fn(data)  # type: ignore[no-any-return]

    return multiplexed
