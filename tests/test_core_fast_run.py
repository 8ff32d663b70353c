"""fto_run's loop for the explicit-Euler GMO, ESO and FTO (the state kept in locals, any sample that needs
more handed to the general step) gives what the general per-sample step gives, bit for bit: a batch run
equals stream steps (``fto_stream_step``: always the general step) with no sub-steps, with a ``max_step``
only some irregular intervals exceed (the two paths alternating inside one run), across blocks, and after a
sample that is refused (the state is that of the samples before it)."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi import core
from fto_fmi.errors import CoreError
from fto_fmi.observers import ObserverTerms, make_observer


def _terms(n: int, samples: int, seed: int) -> ObserverTerms:
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.5e-3, 1.5e-3, samples)
    steps[rng.integers(1, samples, samples // 20)] = 4e-3  # a few long intervals
    t = np.cumsum(steps)
    p = np.cumsum(rng.normal(0, 0.01, (samples, n)), axis=0)
    tau_p = rng.normal(0, 1.0, (samples, n)) + np.where(rng.random((samples, 1)) < 0.3, 5.0, 0.0)
    return ObserverTerms(t, p=p, tau_p=tau_p)


@pytest.mark.parametrize("name", ["GMO", "ESO", "FTO"])
@pytest.mark.parametrize("n", [2, 5])
@pytest.mark.parametrize("max_step", [None, 2e-3])
def test_batch_equals_stream_steps(name: str, n: int, max_step: float | None) -> None:
    terms = _terms(n, 3000, n)
    obs = make_observer(name, n)
    batch = core.Stream(obs, max_step)
    got = np.concatenate([batch.run(terms.slice(slice(a, b))) for a, b in ((0, 1), (1, 1700), (1700, 3000))])
    stream = core.Stream(obs, max_step)
    want = np.array([stream.step(terms.row(k)) for k in range(len(terms))])
    assert got.tobytes() == want.tobytes()
    assert batch.states().tobytes() == stream.states().tobytes() and batch.samples_seen == stream.samples_seen


@pytest.mark.parametrize("name", ["GMO", "ESO", "FTO"])
def test_a_refused_sample_leaves_the_state_of_the_ones_before(name: str) -> None:
    terms = _terms(2, 1000, 7)
    bad = terms.p.copy()
    bad[600, 1] = np.inf
    stream = core.Stream(make_observer(name, 2))
    with pytest.raises(CoreError, match=r"sample 600: p\[1\] is not finite"):
        stream.run(ObserverTerms(terms.t, p=bad, tau_p=terms.tau_p))
    steps = core.Stream(make_observer(name, 2))
    for k in range(600):
        steps.step(terms.row(k))
    assert stream.states().tobytes() == steps.states().tobytes() and stream.samples_seen == 600
    rest = stream.run(terms.slice(slice(600, 1000)))
    assert rest.tobytes() == np.array([steps.step(terms.row(k)) for k in range(600, 1000)]).tobytes()
