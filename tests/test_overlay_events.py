"""The overlay's ``/fto/events`` payloads built a group at a time (fto_fmi.analysis.sinks.overlay_events) are
byte for byte those of the event-by-event CDR encoder (``cdr.encode_collision_event``), which
``test_analyze`` decodes with mcap-ros2-support: every string length (so every padding), non-ASCII names,
NaN ends, negative and extreme stamps, events of one group far apart in the list; a stamp whose seconds
leave CDR's int32 is refused as before."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from fto_fmi.analysis.sinks.overlay_events import collision_event_payloads
from fto_fmi.logs import cdr


def _reference(stamps: list[int], keys: list[tuple[str, str, int, str]], values: np.ndarray) -> list[bytes]:
    return [cdr.encode_collision_event(s, *k, tuple(v)) for s, k, v in zip(stamps, keys, values.tolist(),
                                                                              strict=True)]


def test_payloads_are_the_event_encoders_bytes() -> None:
    rng = np.random.default_rng(3)
    observers = ["FTO", "ESO", "GMO", "ndob_ü", "S"]
    joints = ["j", "joint_two", "élbow", "", "a" * 13]
    levels = ["contact", "collision"]
    n = 700
    keys = [(observers[rng.integers(5)], joints[rng.integers(5)], int(rng.integers(0, 7)), levels[rng.integers(2)])
            for _ in range(n)]
    values = rng.standard_normal((n, 5)) * 10.0 ** rng.integers(-300, 300, (n, 5))
    values[::3, 1] = np.nan
    values[::7, 2] = np.nan
    values[5] = (0.0, -0.0, np.inf, -np.inf, 5e-324)
    stamps = [int(s) for s in rng.integers(-(2**31) * 10**9, (2**31 - 1) * 10**9, n)]
    stamps[:4] = [0, -1, (2**31 - 1) * 10**9 + 999_999_999, -(2**31) * 10**9]
    assert collision_event_payloads(stamps, keys, values) == _reference(stamps, keys, values)
    assert collision_event_payloads([], [], np.zeros((0, 5))) == []


@pytest.mark.parametrize("stamp", [2**31 * 10**9, -(2**31) * 10**9 - 1])
def test_a_stamp_outside_cdr_seconds_is_refused_as_before(stamp: int) -> None:
    keys = [("FTO", "j1", 0, "contact")] * 2
    values = np.zeros((2, 5))
    with pytest.raises(struct.error) as before:
        _reference([0, stamp], keys, values)
    with pytest.raises(struct.error) as now:
        collision_event_payloads([0, stamp], keys, values)
    assert str(now.value) == str(before.value)
