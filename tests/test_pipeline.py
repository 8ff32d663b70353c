"""The one estimation path: chunking, joint mapping, resets asked for by the source."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fto_fmi.errors import SampleError
from fto_fmi.observers import make_observer
from fto_fmi.pipeline import StreamingEstimator, estimate
from fto_fmi.robots import Planar2Link
from fto_fmi.samples import RESETS_KEY
from fto_fmi.sim import SimRun


def observers() -> list:
    return [make_observer("FTO", 2), make_observer("GMO", 2), make_observer("NDOB", 2)]


def test_chunk_size_does_not_change_the_estimates(paper_run: SimRun) -> None:
    one = estimate(paper_run.samples, Planar2Link(), observers(), chunk=1 << 20)
    small = estimate(paper_run.samples, Planar2Link(), observers(), chunk=333)
    for name in one.tau_ext:
        assert np.array_equal(one.tau_ext[name], small.tau_ext[name])


def test_resets_of_the_source_restart_the_observers(paper_run: SimRun) -> None:
    """A record whose source saw a restart at t = 2.0 s is estimated as two records back to back."""
    s = paper_run.samples
    k = int(np.searchsorted(s.t, 2.0))
    marked = replace(s, meta={RESETS_KEY: [(float(s.t[k]), "restart")]})
    whole = estimate(marked, Planar2Link(), observers(), chunk=1000)
    first = estimate(s.take(slice(0, k)), Planar2Link(), observers())
    second = estimate(s.take(slice(k, None)), Planar2Link(), observers())
    for name in whole.tau_ext:
        assert np.array_equal(whole.tau_ext[name], np.vstack([first.tau_ext[name], second.tau_ext[name]]))
    # cropping keeps the reset at its time
    cropped = marked.crop(1.0, 3.0)
    assert cropped.reset_indices().tolist() == [int(np.searchsorted(cropped.t, 2.0))]
    assert marked.crop(2.5, 3.0).reset_indices().size == 0


def test_streaming_twin_equals_batch(paper_run: SimRun) -> None:
    s = paper_run.samples.take(slice(0, 500))
    batch = estimate(s, Planar2Link(), observers())
    live = StreamingEstimator(Planar2Link(), observers())
    rows = [live.step(s.t[k], s.q[k], s.qd[k], s.tau[k]) for k in range(len(s))]
    for name in batch.tau_ext:
        assert np.array_equal(np.array([r[name] for r in rows]), batch.tau_ext[name])
    with pytest.raises(SampleError, match="finite q, qd, tau of 2 joints"):
        live.step(1.0, np.array([np.nan, 0.0]), s.qd[0], s.tau[0])
