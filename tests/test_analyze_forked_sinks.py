"""The figures written in a forked child beside the other sinks: the same files as one after the other,
the child's error raised in the parent (and the tables still complete), no fork from a threaded process."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.analysis import AnalyzeOptions, forked_sinks, read_samples, run_analysis
from fto_fmi.analysis.sinks import LogJob, write_all
from fto_fmi.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "logs" / "paper.mcap"


@pytest.fixture(scope="module")
def analysis():
    opts = AnalyzeOptions()
    return run_analysis(read_samples(PAPER, opts), opts, name="paper"), opts


def test_forked_figures_write_the_same_files_as_one_after_the_other(tmp_path: Path, analysis,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    result, opts = analysis
    started = []
    real = forked_sinks.start
    monkeypatch.setattr(forked_sinks, "start", lambda *a: started.append(a) or real(*a))
    heard: list[str] = []
    job = LogJob(PAPER, "paper", opts)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    forked = write_all(result, tmp_path / "a", job, on_sink=heard.append)
    serial = write_all(result, tmp_path / "b", job, threads=False)
    assert len(started) == 1 and [m.__name__.rsplit(".", 1)[-1] for m in started[0][0]] == ["overview", "plots"]
    assert forked == serial and sorted(heard) == ["events", "overlay", "overview", "plots", "tables"]
    for name in forked:
        a, b = (tmp_path / d / name for d in "ab")
        assert a.stat().st_size > 0
        if name.endswith(".csv"):
            assert a.read_bytes() == b.read_bytes()
    png = [n for n in forked if n.endswith(".png")]
    assert png == ["overview.png", "joint1.png", "joint2.png"]


def test_an_error_in_the_forked_figures_is_raised_in_the_parent(tmp_path: Path, analysis) -> None:
    result, _ = analysis
    bad = AnalyzeOptions(plot_format="bmp")  # plots refuse it with a ParameterError
    with pytest.raises(ParameterError, match="plot format 'bmp'"):
        write_all(result, tmp_path, LogJob(PAPER, "paper", bad))
    assert (tmp_path / "estimates.csv").stat().st_size > 0  # the parent's sinks ran to the end


def test_no_fork_while_other_threads_run(tmp_path: Path, analysis, monkeypatch: pytest.MonkeyPatch) -> None:
    result, opts = analysis
    monkeypatch.setattr(forked_sinks, "start", lambda *a: pytest.fail("forked with a thread running"))
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        files = write_all(result, tmp_path, LogJob(PAPER, "paper", opts))
    finally:
        stop.set()
        other.join()
    assert "joint1.png" in files and np.isfinite(result.summary.observers["FTO"].joints["joint1"].rmse or 0.0)
