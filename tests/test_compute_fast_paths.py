"""The faster paths of detection and scoring (issue 15: estimate + detect + score CPU) give what the plain
formulations give, bit for bit on this machine — they are the same comparisons, selections and element-wise
operations in the same order:

- ``segment_argmax``: the loop of one ``argmax`` per segment (long segments) and the one-pass gather (short
  ones) both equal ``np.argmax`` per segment, ties and -inf included;
- ``_episodes``: the on-periods from the state's changes equal those of the ±1 steps of its int8 difference;
- ``lead_span``: the bisected slice keeps the samples the mask ``t0 + skip <= t < t0 + lead_in`` keeps;
- ``error_scores``: per-joint contiguous columns equal the [N, n] row path (the three functions' steps),
  with every, part of the, or an irregular selection of samples, and none quiet or all quiet."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.detect import LONG_SEGMENTS, _episodes, lead_span, segment_argmax
from fto_fmi.metrics import _error_scores_rows, error_scores


def _argmax_each(x: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> list[int]:
    return [a + int(np.argmax(x[a:b])) for a, b in zip(starts.tolist(), stops.tolist(), strict=True)]


@pytest.mark.parametrize("mean_length", [3, 40, LONG_SEGMENTS, 5000])
def test_segment_argmax_both_paths_equal_argmax_per_segment(mean_length: int) -> None:
    rng = np.random.default_rng(mean_length)
    n = 200_000
    x = np.round(rng.normal(0, 1, n), 1)  # many ties inside a segment
    x[rng.integers(0, n, 300)] = -np.inf
    count = max(n // (2 * mean_length), 1)
    cuts = np.sort(rng.choice(np.arange(1, n), size=2 * count, replace=False))
    starts, stops = cuts[0::2], cuts[1::2]
    assert segment_argmax(x, starts, stops).tolist() == _argmax_each(x, starts, stops)


def test_episodes_equal_the_int8_difference() -> None:
    rng = np.random.default_rng(3)
    for trial in range(400):
        n = int(rng.integers(0, 60)) if trial < 350 else int(rng.integers(1000, 5000))
        state = rng.random(n) < rng.random()
        d = np.diff(state.astype(np.int8), prepend=np.int8(0), append=np.int8(0))
        onsets, ends = _episodes(state)
        assert onsets.tolist() == np.flatnonzero(d == 1).tolist(), trial
        assert ends.tolist() == np.flatnonzero(d == -1).tolist(), trial
        assert onsets.dtype == ends.dtype == np.int64


def test_lead_span_keeps_what_the_mask_keeps() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        t = np.cumsum(rng.uniform(1e-4, 2e-3, int(rng.integers(1, 3000)))) + rng.uniform(-5, 5)
        skip, lead_in = sorted(rng.uniform(-0.1, 2.0, 2))
        if rng.random() < 0.2:
            skip, lead_in = lead_in, skip  # skip beyond the lead-in: nothing
        mask = (t >= t[0] + skip) & (t < t[0] + lead_in)
        assert np.flatnonzero(mask).tolist() == np.arange(t.size)[lead_span(t, skip, lead_in)].tolist()
    assert lead_span(np.zeros(0), 0.0, 1.0) == slice(0, 0)


@pytest.mark.parametrize("n_joints", [2, 3, 7])
@pytest.mark.parametrize("selection", ["all", "part", "irregular"])
@pytest.mark.parametrize("quiet_kind", ["some", "all", "none"])
def test_error_scores_columns_equal_the_row_path(n_joints: int, selection: str, quiet_kind: str) -> None:
    rng = np.random.default_rng(n_joints)
    n = 30_000
    ref = np.zeros((n, n_joints))
    for j in range(n_joints):
        for k0 in rng.integers(0, n - 800, 6):
            ref[k0:k0 + rng.integers(50, 800), j] = rng.normal(0, 4)
    est = ref + rng.normal(0, 0.05, (n, n_joints)) * 10.0 ** rng.integers(-2, 3, n_joints)
    mask = {"all": np.ones(n, dtype=bool), "part": np.arange(n) > 7000,
            "irregular": rng.random(n) < 0.7}[selection]
    quiet = {"some": ~(ref != 0).any(axis=1) & (rng.random(n) < 0.9), "all": np.ones(n, dtype=bool),
             "none": np.zeros(n, dtype=bool)}[quiet_kind]
    got = error_scores(est, ref, mask, quiet)
    want = _error_scores_rows(est, ref, mask, quiet)
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype and g.shape == w.shape
        assert g.tobytes() == w.tobytes()
