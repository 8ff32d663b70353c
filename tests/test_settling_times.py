"""metrics.settling_times (many windows of one joint in one pass) equals metrics.settling_time called per
window — the same comparisons and the same subtraction of two recorded times, so equal bit for bit on any
machine — on random windows with empty ones, windows ending outside the band, NaN estimates and
windows touching each other; overlapping or unsorted windows are refused. And detect.segment_argmax
(the events' peaks in one pass) equals np.argmax per segment, ties included."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.metrics import settling_time, settling_times


def _case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = 5_000
    t = np.cumsum(rng.uniform(0.0005, 0.0015, n))
    ref = np.where(rng.random(n) < 0.3, rng.normal(0, 3, n), 0.0)
    est = ref + rng.normal(0, 0.2, n) * rng.choice([0.1, 1.0, 5.0], n)
    est[rng.integers(0, n, 40)] = np.nan
    cuts = np.sort(rng.choice(np.arange(n + 1), size=120, replace=False))
    cuts[-1] = n  # the last window runs to the record's end
    starts, stops = cuts[:-1].copy(), cuts[1:].copy()
    stops[::7] = starts[::7]  # some empty windows
    bands = rng.uniform(0.05, 1.0, starts.size)
    return est, ref, t, starts, stops, bands


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equals_settling_time_per_window(seed: int) -> None:
    est, ref, t, starts, stops, bands = _case(seed)
    got = settling_times(est, ref, t, starts, stops, bands)
    want = np.array([settling_time(est[a:b], ref[a:b], t[a:b], float(t[a]) if b > a else 0.0, band)
                     for a, b, band in zip(starts, stops, bands, strict=True)])
    assert np.array_equal(got, want, equal_nan=True)
    assert np.isnan(got).any() and (got == 0.0).any() and (got > 0).any()  # every kind of result occurs


def test_no_windows_and_never_outside() -> None:
    t = np.arange(10) * 0.1
    x = np.zeros(10)
    assert settling_times(x, x, t, np.zeros(0), np.zeros(0), np.zeros(0)).size == 0
    assert settling_times(x, x, t, np.array([0, 5]), np.array([5, 10]), np.array([0.1, 0.1])).tolist() == [0.0, 0.0]


def test_refuses_overlapping_windows() -> None:
    t = np.arange(10) * 0.1
    x = np.zeros(10)
    with pytest.raises(ValueError, match=r"^settling windows must be sorted and must not overlap$"):
        settling_times(x, x, t, np.array([0, 4]), np.array([5, 10]), np.array([0.1, 0.1]))


def test_segment_argmax_equals_argmax_per_segment() -> None:
    """detect's peaks: the first largest value of each segment, as np.argmax per segment (ties included)."""
    from fto_fmi.detect import segment_argmax

    rng = np.random.default_rng(9)
    x = np.round(rng.normal(0, 1, 20_000), 1)  # rounded: many ties inside a segment
    x[rng.integers(0, x.size, 50)] = -np.inf
    cuts = np.sort(rng.choice(np.arange(1, x.size), size=400, replace=False))
    starts, stops = cuts[0::2], cuts[1::2]
    got = segment_argmax(x, starts, stops)
    want = np.array([a + int(np.argmax(x[a:b])) for a, b in zip(starts, stops, strict=True)])
    assert np.array_equal(got, want)
    assert segment_argmax(x, np.zeros(0), np.zeros(0)).size == 0
    assert segment_argmax(x, np.array([5]), np.array([x.size])).tolist() == [5 + int(np.argmax(x[5:]))]
    with pytest.raises(ValueError, match=r"^segment_argmax: empty segment$"):
        segment_argmax(x, np.array([3]), np.array([3]))
