"""analyze_log frees the measured joint states (q, qd, τ) before the sinks when no output needs them
(:func:`fto_fmi.analysis.compute.without_joint_states`, :func:`fto_fmi.analysis.log.needs_joint_states`):
every output is byte for byte the one written with them kept, the overlay of an input it cannot copy raw
still gets them, and the analysis handed in is not changed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fto_fmi.analysis import AnalyzeOptions, analyze_log, read_samples, run_analysis
from fto_fmi.analysis import log as log_module
from fto_fmi.analysis.compute import without_joint_states
from fto_fmi.analysis.log import needs_joint_states
from fto_fmi.logs.mcap_io import McapWriter
from fto_fmi.sim import get_scenario

OBS = ("FTO", "ESO", "GMO")


@pytest.fixture(scope="module")
def samples():
    return get_scenario("collision").run(seed=2).samples.crop(0.0, 2.0)


@pytest.fixture(scope="module")
def mcap_log(tmp_path_factory, samples) -> Path:
    path = tmp_path_factory.mktemp("logs") / "run.mcap"
    with McapWriter(path) as writer:
        writer.write_samples(samples, t0_ns=1_700_000_000_000_000_000)
    return path


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _analyse_both_ways(log: Path, out: Path, opts: AnalyzeOptions, monkeypatch: pytest.MonkeyPatch,
                       ) -> tuple[dict[str, bytes], dict[str, bytes], list[bool]]:
    """The outputs with the joint states released where analyze_log decides so, and with them kept."""
    decided: list[bool] = []
    real = log_module.needs_joint_states

    def spy(*args: object) -> bool:
        decided.append(real(*args))  # type: ignore[arg-type]
        return decided[-1]
    monkeypatch.setattr(log_module, "needs_joint_states", spy)
    analyze_log(log, out / "released", "run", opts)
    monkeypatch.setattr(log_module, "needs_joint_states", lambda *_a: True)
    analyze_log(log, out / "kept", "run", opts)
    return _files(out / "released" / "run"), _files(out / "kept" / "run"), decided


def test_mcap_outputs_are_the_same_without_the_joint_states(tmp_path, mcap_log, monkeypatch) -> None:
    opts = AnalyzeOptions(observers=OBS)
    released, kept, decided = _analyse_both_ways(mcap_log, tmp_path, opts, monkeypatch)
    assert decided == [False]  # an MCAP's overlay copies it raw: nothing needs q, qd, τ
    assert {"estimates.csv", "estimates.parquet", "events.csv", "overlay.mcap", "summary.json"} <= set(kept)
    assert any(name.endswith(".png") for name in kept)
    assert released.keys() == kept.keys()
    for name in kept:
        assert released[name] == kept[name], name


def test_a_table_log_keeps_them_for_its_overlay(tmp_path, samples, monkeypatch) -> None:
    from fto_fmi.logs import write_table

    csv_log = tmp_path / "run.csv"
    write_table(samples, csv_log)
    opts = AnalyzeOptions(observers=("FTO", "GMO"), plots=False)
    released, kept, decided = _analyse_both_ways(csv_log, tmp_path, opts, monkeypatch)
    assert decided == [True]  # its overlay writes /joint_states from q, qd, τ
    assert released == kept
    no_overlay = AnalyzeOptions(observers=("FTO", "GMO"), plots=False, overlay=False)
    a = run_analysis(read_samples(csv_log, no_overlay), no_overlay)
    assert not needs_joint_states(a, csv_log, no_overlay)


def test_without_joint_states_leaves_the_analysis_alone(mcap_log) -> None:
    opts = AnalyzeOptions(observers=("FTO",))
    analysis = run_analysis(read_samples(mcap_log, opts), opts)
    s = analysis.samples
    light = without_joint_states(analysis)
    assert analysis.samples is s and s.q.shape[0] == len(s)  # unchanged
    ls = light.samples
    for arr in (ls.q, ls.qd, ls.tau):
        assert arr.shape == (0, s.n_joints) and not arr.flags.writeable
    assert ls.t is s.t and ls.tau_ext_ref is s.tau_ext_ref and ls.meta is s.meta
    assert ls.joint_names == s.joint_names and len(ls) == len(s) and ls.n_joints == s.n_joints
    assert light.estimates.tau_ext is analysis.estimates.tau_ext and light.summary is analysis.summary
    assert light.detections is analysis.detections and light.episodes is analysis.episodes
    with pytest.raises(IndexError):
        ls.q[len(s) - 1]  # a late reader fails instead of reading values
    assert np.array_equal(light.estimates.tau_ext["FTO"], analysis.estimates.tau_ext["FTO"])
