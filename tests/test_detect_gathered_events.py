"""detect() gathers its events' times and peaks with one index per array and tests for NaN by the largest
|τ̂| (instead of a float() per value and an [N] NaN mask): the same events, field for field and type for
type, as the loop it replaced (kept here as the reference), on noisy records with NaN runs, an event
still on at the record's end, re-settling blanks and one to three joints."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.detect import LEVELS, DetectorConfig, Event, detect, hysteresis_episodes, segment_argmax, sort_key


def _reference_events(t: np.ndarray, x: np.ndarray, names: tuple[str, ...], det) -> list[Event]:
    """The events as the loop before built them, from the thresholds and arming index detect() found."""
    thr, arm = det.thresholds, int(np.searchsorted(t, det.armed_at))
    events = []
    for j, name in enumerate(names):
        raw = x[arm:, j]
        col = np.abs(raw)
        peak_of = np.where(np.isnan(col), -np.inf, col) if np.isnan(col).any() else col
        for level in LEVELS:
            lo, hi = thr.pair(level)
            onsets, ends = hysteresis_episodes(col, lo[j], hi[j])
            peaks = segment_argmax(peak_of, onsets, ends)
            for k0, k1, kp in zip(onsets.tolist(), ends.tolist(), peaks.tolist(), strict=True):
                closed = k1 < col.size
                events.append(Event(j, name, level, float(t[arm + k0]), arm + k0, float(raw[kp]),
                                    float(t[arm + kp]), float(t[arm + k1]) if closed else None,
                                    arm + k1 if closed else None))
    events.sort(key=sort_key)
    return events


def _record(seed: int, n: int, rows: int = 6000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(rows) * 1e-3
    x = rng.normal(0, 0.05, (rows, n))
    for j in range(n):
        for k0 in rng.integers(1200, rows - 400, 6):
            x[k0:k0 + rng.integers(20, 400), j] += rng.choice([-1, 1]) * rng.uniform(1, 20)
    x[-50:, 0] = 30.0  # on at the end: no end time
    return t, x


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("nan", [False, True])
@pytest.mark.parametrize("blank", [False, True])
def test_events_are_the_loops(n: int, nan: bool, blank: bool) -> None:
    t, x = _record(n * 10 + nan * 2 + blank, n)
    if nan:
        x[2500:2510, -1] = np.nan
        x[3000, 0] = np.nan
    mask = None
    if blank:
        mask = np.zeros(t.size, dtype=bool)
        mask[4000:4050] = True
    names = tuple(f"j{j}" for j in range(n))
    det = detect(t, x, names, DetectorConfig(), blank=mask)
    xs = x if mask is None else np.where(~mask[:, None], x, 0.0)
    want = _reference_events(t, xs, names, det)
    assert len(det.events) == len(want) and len(want) >= 3
    for got, ref in zip(det.events, want, strict=True):
        assert got == ref
        for field in ("onset", "onset_index", "peak", "peak_time", "end", "end_index"):
            assert type(getattr(got, field)) is type(getattr(ref, field)), field
    assert any(e.end is None for e in det.events)
