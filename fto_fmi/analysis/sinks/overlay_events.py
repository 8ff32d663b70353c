"""The CDR payloads of the overlay's ``/fto/events`` messages, built a group at a time.

:func:`collision_event_payloads` gives, byte for byte, what :func:`fto_fmi.logs.cdr.encode_collision_event`
gives event by event: the events of one (observer, joint, joint index, level) share every byte but the
header stamp (s, ns) and the five float64 values at the end, so a group's payloads are one zero-valued
template repeated in a [g, size] uint8 array with those fields written as columns (~10x cheaper than
encoding each event with ``struct`` on the benchmark log's 3 000 events).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np

from ...logs import cdr

#: int32 range of a CDR ``builtin_interfaces/Time.sec``; a stamp outside it is left to the event encoder
#: (which refuses it, as before).
_SEC_RANGE = (-(2**31), 2**31 - 1)
#: Byte offsets of the header stamp in the payload (after the 4-byte encapsulation header).
_SEC_AT, _NSEC_AT = 4, 8
#: float64 values at the end of every payload: onset, end, duration, peak, peak_time.
_VALUES = 5
_Values = tuple[float, float, float, float, float]  # what cdr.encode_collision_event takes


def collision_event_payloads(stamps_ns: Sequence[int], keys: Sequence[tuple[str, str, int, str]],
                             values: np.ndarray) -> list[bytes]:
    """The CDR payload of each event: header stamp ``stamps_ns[i]`` (ns), ``keys[i]`` = (observer, joint,
    joint index, level), ``values[i]`` = (onset, end, duration, peak, peak_time) in s and N·m (NaN for an
    end not reached); in the order given."""
    n = len(keys)
    vals = np.ascontiguousarray(values, dtype=np.float64).reshape(n, _VALUES)
    stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(n)
    sec = stamps // 1_000_000_000
    nsec = stamps - sec * 1_000_000_000
    groups: dict[tuple[str, str, int, str], list[int]] = {}
    for i, key in enumerate(keys):
        groups.setdefault(key, []).append(i)
    out: list[bytes] = [b""] * n
    for (observer, joint, joint_index, level), members in groups.items():
        idx = np.array(members, dtype=np.int64)
        in_range = (sec[idx] >= _SEC_RANGE[0]) & (sec[idx] <= _SEC_RANGE[1])
        if not in_range.all():  # the encoder's own error (a stamp past 2038 or before 1902)
            i = int(idx[np.argmin(in_range)])
            row = cast(_Values, tuple(vals[i].tolist()))  # a row of vals: _VALUES floats
            cdr.encode_collision_event(int(stamps[i]), observer, joint, joint_index, level, row)
        template = cdr.encode_collision_event(0, observer, joint, joint_index, level, cast(_Values, (0.0,) * _VALUES))
        size = len(template)
        fields = np.dtype({"names": ["sec", "nsec", "values"], "formats": ["<i4", "<u4", ("<f8", (_VALUES,))],
                           "offsets": [_SEC_AT, _NSEC_AT, size - 8 * _VALUES], "itemsize": size})
        rec = np.empty((idx.size, size), dtype=np.uint8)
        rec[:] = np.frombuffer(template, dtype=np.uint8)
        view = rec.reshape(-1).view(fields)
        view["sec"] = sec[idx]
        view["nsec"] = nsec[idx]
        view["values"] = vals[idx]
        data = rec.tobytes()
        for k, i in enumerate(members):
            out[i] = data[k * size:(k + 1) * size]
    return out
