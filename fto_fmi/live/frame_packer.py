"""A DBC message's payload packed with integer shifts: what cantools' ``encode(values, scaling=True,
strict=False)`` gives, byte for byte, for a message whose signals each occupy a contiguous run of bits.

A signal of a plain message (not multiplexed, not a container, integer raw values) is found, by encoding probe
values with cantools itself, to be ``raw << shift`` of the payload read as one big-endian integer (a
big-endian signal) or as one little-endian integer (a little-endian one). Packing a frame is then, per
signal, the clamp to the signal's range, the signal's own scaled → raw conversion (cantools'), a mask (two's
complement for signed signals) and a shift; constant signals (a motor id) are packed once. Every packer is
checked against cantools on edge and random values when it is made; a message it does not fit gets None
(the caller keeps cantools).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..errors import ParameterError

#: Random probe rows a packer is checked on against cantools when it is made (besides the range edges).
CHECK_ROWS = 24


def _layout(msg: Any, sig: Any) -> tuple[bool, int] | None:
    """(big-endian view, shift) such that the payload of ``sig`` alone at raw value r is ``r << shift`` in that
    view of the payload; None when no single shift does."""
    length = int(msg.length)
    width = int(sig.length)
    zeros = {s.name: 0 for s in msg.signals}
    full = (1 << width) - 1
    probes = [1, full, 0x5555555555555555 & full, 0x3333333333333333 & full, 1 << (width - 1)]
    views: dict[bool, set[int]] = {True: set(), False: set()}
    for raw in probes:
        value = raw - (1 << width) if sig.is_signed and raw >> (width - 1) else raw
        data = msg.encode({**zeros, sig.name: value}, scaling=False, strict=False)
        for big in (True, False):
            word = int.from_bytes(data, "big" if big else "little")
            shift = (word.bit_length() - raw.bit_length()) if word else -1
            views[big].add(shift if shift >= 0 and word == raw << shift else -1)
    for big in (True, False):
        if len(views[big]) == 1 and -1 not in views[big] and next(iter(views[big])) + width <= 8 * length:
            return big, next(iter(views[big]))
    return None


def shift_packer(msg: Any, dynamic: Sequence[str],
                 constants: Mapping[str, float]) -> Callable[[Sequence[float]], bytes] | None:
    """``values → payload`` of ``msg`` with the signals ``dynamic`` given per frame (in that order, physical
    units) and ``constants`` fixed; None when the message does not fit (see the module docstring). A value
    that is not finite is a ParameterError; values outside a signal's range saturate at its end."""
    codec = getattr(msg, "_codecs", None)
    if msg.is_container or not codec or codec.get("multiplexers"):
        return None
    signals = {s.name: s for s in msg.signals}
    if set(dynamic) | set(constants) != set(signals) or set(dynamic) & set(constants):
        return None
    steps = []
    for name in (*dynamic, *constants):
        sig = signals[name]
        if sig.is_float or getattr(sig.conversion, "is_float", False):
            return None
        where = _layout(msg, sig)
        if where is None:
            return None
        lo = -math.inf if sig.minimum is None else float(sig.minimum)
        hi = math.inf if sig.maximum is None else float(sig.maximum)
        steps.append((name, lo, hi, sig.conversion.numeric_scaled_to_raw, (1 << sig.length) - 1, where[1], where[0]))
    length = int(msg.length)
    mtype = msg.name

    live = steps[:len(dynamic)]
    from_bytes = int.from_bytes
    isfinite = math.isfinite

    def words(parts: Sequence[tuple[Any, ...]], values: Sequence[float], be: int, le: int) -> tuple[int, int]:
        """The payload's big- and little-endian words with ``values`` of ``parts`` OR-ed in."""
        for (name, lo, hi, to_raw, mask, shift, big), v in zip(parts, values, strict=True):
            if not isfinite(v):
                raise ParameterError(f"{mtype}.{name}: value {v} is not finite")
            bits = (to_raw(lo if v < lo else hi if v > hi else v) & mask) << shift  # clamped, cantools' raw
            if big:
                be |= bits
            else:
                le |= bits
        return be, le

    fixed_be, fixed_le = words(steps[len(dynamic):], [float(constants[s[0]]) for s in steps[len(dynamic):]], 0, 0)

    if any(not (step[6] and math.isfinite(step[1]) and math.isfinite(step[2])) for step in live):
        # a little-endian signal among them, or one without a range: both words, every value checked
        def pack(values: Sequence[float]) -> bytes:
            be, le = words(live, values, fixed_be, fixed_le)
            if le:
                be |= from_bytes(le.to_bytes(length, "little"), "big")
            return be.to_bytes(length, "big")
    else:  # every per-frame signal big-endian with a finite range (the arm protocol's): one word, inlined
        fixed = fixed_be | (from_bytes(fixed_le.to_bytes(length, "little"), "big") if fixed_le else 0)
        plan = [(lo, hi, to_raw, mask, shift) for _, lo, hi, to_raw, mask, shift, _ in live]

        def pack(values: Sequence[float]) -> bytes:
            word = fixed
            for (lo, hi, to_raw, mask, shift), v in zip(plan, values):  # noqa: B905 - lengths checked below
                if not lo <= v <= hi:
                    if not isfinite(v):
                        break
                    v = lo if v < lo else hi
                word |= (to_raw(v) & mask) << shift
            else:
                if len(values) == len(plan):
                    return word.to_bytes(length, "big")
            words(live, values, 0, 0)  # raises for the value that is not finite (or the lengths that differ)
            raise AssertionError("unreachable")

    try:
        agrees = _agrees(msg, pack, dynamic, constants, [s[1:3] for s in live])
    except Exception:  # noqa: BLE001 - whatever fails in the check, cantools' own encoder is the answer
        agrees = False
    return pack if agrees else None


def _agrees(msg: Any, pack: Callable[[Sequence[float]], bytes], dynamic: Sequence[str],
            constants: Mapping[str, float], ranges: Sequence[tuple[float, float]]) -> bool:
    """``pack`` gives cantools' payload on the range edges, beyond them, and on random values."""
    rng = random.Random(0x5EED)

    def span(lo: float, hi: float) -> tuple[float, float]:
        return (lo if math.isfinite(lo) else -1e6), (hi if math.isfinite(hi) else 1e6)

    rows = [[span(*r)[0] for r in ranges], [span(*r)[1] for r in ranges],
            [span(*r)[0] - 1.0 for r in ranges], [span(*r)[1] + 1.0 for r in ranges], [0.0 for _ in ranges]]
    rows += [[rng.uniform(*span(*r)) for r in ranges] for _ in range(CHECK_ROWS)]
    for row in rows:
        values = {**constants, **{name: min(max(v, r[0]), r[1]) for name, v, r in zip(dynamic, row, ranges,
                                                                                         strict=True)}}
        if pack(row) != bytes(msg.encode(values, scaling=True, strict=False)):
            return False
    return True
