"""The compiled core's observers in threads (:func:`fto_fmi.pipeline.estimate` ``threads=True``, and
:func:`~fto_fmi.analysis.compute.run_analysis`'s detection per observer in threads) give bit for bit what
one after the other gives, and what each observer's stream gives alone chunk by chunk; progress and errors
come in the same order."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fto_fmi import pipeline
from fto_fmi.analysis import AnalyzeOptions
from fto_fmi.analysis.compute import run_analysis
from fto_fmi.analysis.summary import slow_json_text
from fto_fmi.errors import CoreError
from fto_fmi.observers import compute_terms, make_observer
from fto_fmi.pipeline import estimate, make_stream
from fto_fmi.robots import Planar2Link
from fto_fmi.samples import RESETS_KEY
from fto_fmi.sim import SimRun, get_scenario


def _observers() -> list:
    return [make_observer("FTO", 2), make_observer("ESO", 2), make_observer("GMO", 2), make_observer("NDOB", 2)]


@pytest.fixture(scope="module")
def marked() -> object:
    """The collision scenario (with a reference torque) with a restart marked at t = 1.3 s."""
    s = get_scenario("collision").run(seed=3).samples.crop(0.0, 3.0)
    k = int(np.searchsorted(s.t, 1.3))
    return replace(s, meta={RESETS_KEY: [(float(s.t[k]), "restart")]})


def _by_hand(samples, chunk: int) -> dict[str, np.ndarray]:  # noqa: ANN001
    """Each observer's own stream over the chunks and resets, one call after the other (no pipeline)."""
    robot = Planar2Link()
    obs = _observers()
    streams = [make_stream(o) for o in obs]
    resets = set(samples.reset_indices().tolist())
    bounds = sorted(set(range(0, len(samples), chunk)) | resets | {len(samples)})
    parts: dict[str, list[np.ndarray]] = {o.name: [] for o in obs}
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        terms = compute_terms(robot, samples.take(slice(a, b)), {o.family for o in obs})
        for o, st in zip(obs, streams, strict=True):
            if a in resets:
                st.reset()
            parts[o.name].append(st.run(terms))
    return {name: np.vstack(p) for name, p in parts.items()}


@pytest.mark.parametrize("chunk", [97, 1000, 1 << 16])
def test_threads_equal_one_after_the_other_and_the_streams_alone(marked, chunk: int) -> None:
    told: dict[bool, list[int]] = {True: [], False: []}
    got = {th: estimate(marked, Planar2Link(), _observers(), chunk=chunk, threads=th, progress=told[th].append)
           for th in (True, False)}
    alone = _by_hand(marked, chunk)
    assert told[True] == told[False] and sum(told[True]) == len(marked)
    for name, want in alone.items():
        assert np.array_equal(got[True].tau_ext[name], want)
        assert np.array_equal(got[False].tau_ext[name], want)
    assert got[True].metrics == got[False].metrics and set(got[True].metrics) == set(alone)


def test_more_chunks_than_the_lookahead_keep_their_order(marked, monkeypatch) -> None:
    monkeypatch.setattr(pipeline, "LOOKAHEAD", 1)
    one = estimate(marked, Planar2Link(), _observers(), chunk=50)
    alone = _by_hand(marked, 50)
    for name, want in alone.items():
        assert np.array_equal(one.tau_ext[name], want)


def test_a_diverging_observer_raises_the_same_error_both_ways(paper_run: SimRun) -> None:
    s = paper_run.samples.take(slice(0, 3000))
    errors = []
    for threads in (True, False):
        obs = [make_observer("FTO", 2), make_observer("GMO", 2, K=[1e9, 1e9])]  # explicit Euler blows up
        with pytest.raises(CoreError, match=r"GMO: sample \d+: the observer state diverged") as info:
            estimate(s, Planar2Link(), obs, chunk=200, threads=threads)
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def test_run_analysis_summary_is_byte_identical_with_and_without_threads(marked) -> None:
    opts = AnalyzeOptions(observers=("FTO", "ESO", "GMO"))
    a = run_analysis(marked, opts, name="x", threads=True)
    b = run_analysis(marked, opts, name="x", threads=False)
    assert slow_json_text(a.summary) == slow_json_text(b.summary)
    assert list(a.summary.observers) == ["FTO", "ESO", "GMO"]
    for name in opts.observers:
        da, db = a.detections[name], b.detections[name]
        assert da.events == db.events and da.warnings == db.warnings and da.armed_at == db.armed_at
        assert da.thresholds is not None and db.thresholds is not None
        assert da.thresholds.describe() == db.thresholds.describe()
    for name in opts.observers:
        assert np.array_equal(a.estimates.tau_ext[name], b.estimates.tau_ext[name])
    # each observer analysed alone (no pool) gives its part of the summary
    alone = run_analysis(marked, replace(opts, observers=("ESO",)), name="x")
    assert slow_json_text(alone.summary.observers["ESO"]) == slow_json_text(a.summary.observers["ESO"])


def test_batch_workers_compute_one_after_the_other(marked, tmp_path, monkeypatch) -> None:
    """Inside one_thread_each (a pool's or a Dask worker's task) run_analysis takes no threads; outside it
    does; the summaries are the same."""
    from fto_fmi.analysis import compute
    from fto_fmi.analysis.batch import LogTask, run_task
    from fto_fmi.logs.mcap_io import McapWriter

    used: list[bool] = []
    real = pipeline._run_in_threads

    def spy(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        used.append(True)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "_run_in_threads", spy)
    opts = AnalyzeOptions(observers=("FTO", "GMO"), plots=False)
    threaded = run_analysis(marked, opts, name="x")
    assert used == [True]
    with compute.one_thread_each():
        serial = run_analysis(marked, opts, name="x")
        assert run_analysis(marked, opts, name="x", threads=True) is not None  # told: threads
    assert used == [True, True]
    assert slow_json_text(threaded.summary) == slow_json_text(serial.summary)
    log = tmp_path / "m.mcap"
    with McapWriter(log) as writer:
        writer.write_samples(marked)
    outcome = run_task(LogTask(str(log), str(tmp_path / "out"), "m", opts))
    assert outcome.error is None and outcome.summary is not None
    assert used == [True, True]  # the pool's task: no compute threads
    assert run_analysis(marked, opts, name="x") is not None and used == [True, True, True]  # context left


def test_an_earlier_chunks_error_comes_before_a_later_chunks_terms_error(paper_run: SimRun, monkeypatch) -> None:
    """Terms that fail on chunk 2 while an observer failed on chunk 1: the observer's error, as one chunk
    after the other raises it; the terms' error alone is raised as it is."""
    from fto_fmi.errors import ParameterError

    real = pipeline.compute_terms
    calls = [0]

    def flaky(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls[0] += 1
        if calls[0] == 2:
            raise ParameterError("terms failed here")
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "compute_terms", flaky)
    s = paper_run.samples.take(slice(0, 3000))
    for threads in (True, False):
        calls[0] = 0
        obs = [make_observer("FTO", 2), make_observer("GMO", 2, K=[1e9, 1e9])]
        with pytest.raises(CoreError, match=r"GMO: sample \d+: the observer state diverged"):
            estimate(s, Planar2Link(), obs, chunk=200, threads=threads)
        calls[0] = 0
        told: list[int] = []
        with pytest.raises(ParameterError, match="terms failed here"):
            estimate(s, Planar2Link(), _observers(), chunk=200, threads=threads, progress=told.append)
        assert told == [200]  # the chunk before the failure was finished and told
