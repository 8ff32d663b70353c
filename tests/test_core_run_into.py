"""core.Stream.run(terms, out=...) writes the estimate into the caller's rows (what pipeline.estimate does
chunk by chunk, no copy): bit for bit what run() returns, every observer, continuing one state across
chunks; a wrong ``out`` is a one-line error that leaves the stream's state alone; the pipeline's estimate
is the one of the chunks' returned arrays."""

from __future__ import annotations

import numpy as np
import pytest
from terms_support import random_terms

from fto_fmi import core
from fto_fmi.errors import CoreError
from fto_fmi.observers import OBSERVERS, compute_terms, make_observer
from fto_fmi.pipeline import build_observers, estimate, run_into
from fto_fmi.robots.planar2 import Planar2Link
from fto_fmi.sim import get_scenario


@pytest.mark.parametrize("name", OBSERVERS)
def test_run_into_rows_is_run_bit_for_bit(name: str) -> None:
    x = random_terms(3, 900, seed=7)
    obs = make_observer(name, 3)
    whole = core.Stream(obs).run(x)
    fresh, into = core.Stream(obs), core.Stream(obs)
    chunks = [(0, 300), (300, 301), (301, 900)]
    expect = np.concatenate([fresh.run(x.slice(slice(a, b))) for a, b in chunks])
    out = np.full((900, 3), np.nan)
    for a, b in chunks:
        got = into.run(x.slice(slice(a, b)), out=out[a:b])
        assert np.shares_memory(got, out) and got.shape == (b - a, 3)
    assert np.array_equal(out, expect) and np.array_equal(out, whole)


def test_a_wrong_out_is_refused_and_the_state_kept() -> None:
    x = random_terms(2, 200, seed=3)
    obs = make_observer("FTO", 2)
    stream, ref = core.Stream(obs), core.Stream(obs)
    bad = [np.empty((199, 2)), np.empty((200, 3)), np.empty((200, 2), dtype=np.float32),
           np.empty((2, 200)).T, np.empty((200, 4))[:, ::2]]
    ro = np.empty((200, 2))
    ro.flags.writeable = False
    for out in [*bad, ro]:
        with pytest.raises(CoreError, match="out must be a writeable C-contiguous float64 array"):
            stream.run(x.slice(slice(0, 200)), out=out)
    assert np.array_equal(stream.run(x.slice(slice(0, 200))), ref.run(x.slice(slice(0, 200))))


def test_run_into_a_strided_destination_copies() -> None:
    x = random_terms(2, 50, seed=4)
    obs = make_observer("GMO", 2)
    dest = np.zeros((50, 4))[:, ::2]  # not C-contiguous: run() and a copy
    run_into(core.Stream(obs), x, dest)
    assert np.array_equal(dest, core.Stream(obs).run(x))


def test_pipeline_estimate_is_the_chunks_returned_arrays() -> None:
    samples = get_scenario("collision").run(seed=3).samples.crop(0.0, 1.5)
    robot = Planar2Link(joint_names=samples.joint_names)
    observers = build_observers(list(OBSERVERS), 2)
    chunk = 400  # several chunks, the last one short
    for threads in (False, True):
        est = estimate(samples, robot, observers, chunk=chunk, threads=threads)
        for obs in observers:
            stream = core.Stream(obs)
            parts = [stream.run(compute_terms(robot, samples.take(slice(a, min(a + chunk, len(samples))))))
                     for a in range(0, len(samples), chunk)]
            assert np.array_equal(est.tau_ext[obs.name], np.concatenate(parts)), (obs.name, threads)
