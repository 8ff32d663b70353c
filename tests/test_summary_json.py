"""The summary's one-pass JSON (orjson, :func:`fto_fmi.analysis.summary.fast_json_text`) is the recursive
walk's text (:func:`slow_json_text`: ``walk_json_data`` + ``json.dumps(indent=2)``) byte for byte, and
:func:`json_data` / :func:`to_json_data` are :func:`walk_json_data`, on real summaries and on values built
to hit every difference between orjson's and Python's float text."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from fto_fmi.analysis import AnalyzeOptions
from fto_fmi.analysis import summary as S
from fto_fmi.analysis.batch import BatchSummary, FailedLog
from fto_fmi.analysis.compute import run_analysis
from fto_fmi.sim import get_scenario


@pytest.fixture(scope="module")
def summaries() -> tuple[S.LogSummary, S.LogSummary]:
    """One log's summary with a reference torque, and the same samples analysed without it."""
    samples = get_scenario("collision").run(seed=1).samples.crop(0.0, 3.0)
    opts = AnalyzeOptions(observers=("FTO", "ESO", "GMO"))
    with_ref = run_analysis(samples, opts, log="a.mcap", name="a").summary
    bare = dataclasses.replace(samples, tau_ext_ref=None)
    without = run_analysis(bare, opts, log="b.mcap", name="b").summary
    return with_ref, without


def _same(obj: object) -> str:
    fast, slow = S.fast_json_text(obj), S.slow_json_text(obj)
    assert fast == slow
    assert S.dump_json(obj) == slow
    assert S.json_data(obj) == S.walk_json_data(obj) == S.to_json_data(obj)
    return slow


def test_real_summaries_are_byte_identical(summaries) -> None:
    with_ref, without = summaries
    assert with_ref.reference and not without.reference
    text = _same(with_ref)
    assert '"rmse"' in text and json.loads(text)["observers"]["FTO"]["joints"]
    bare = _same(without)
    assert '"rmse"' not in bare  # the reference-only fields are left out
    assert with_ref.to_json() == text
    assert with_ref.to_dict() == S.walk_json_data(with_ref)


def test_batch_of_logs_with_and_without_reference(summaries) -> None:
    with_ref, without = summaries
    batch = BatchSummary("0", {"observers": ["FTO"], "k": (1, 2.5e-7)}, [with_ref, without],
                         failed=[FailedLog("c.mcap", "c.mcap: truncated: 1e-07 s\nline")], resumed=["x"])
    text = _same(batch)
    logs = json.loads(text)["logs"]
    assert "rmse" in logs[0]["observers"]["FTO"]["joints"]["joint1"]
    assert "rmse" not in logs[1]["observers"]["FTO"]["joints"]["joint1"]


def test_floats_of_every_magnitude_write_as_python_writes_them() -> None:
    rng = np.random.default_rng(7)
    mags = 10.0 ** rng.uniform(-320, 308, 4000) * rng.choice([-1.0, 1.0], 4000)
    decade = rng.uniform(1e-5, 1e-4, 500)  # where orjson writes 0.0000x, Python 1e-05
    small = [float(f"{d}e-{e}") for d in range(1, 10) for e in range(5, 10)]
    edge = [0.0, -0.0, 1.0, 1e15, 1e16, 1e-4, 1e-5, 9.999999999999999e-5, 5e-324, 1.7976931348623157e308,
            2.2250738585072014e-308, 123456789012345680.0, 0.1, 1 / 3]
    values = [float(v) for v in (*mags, *decade, *small, *edge)]
    obj = {"list": values, "nested": [[v, {"v": v}] for v in values[:200]], "scalar": values[0]}
    _same(obj)
    _same(values)


def test_strings_that_look_like_numbers_are_left_alone() -> None:
    tricky = ["1e-7", ": 1e-7", "0.00001", " 2.5e-6,", "x: 0.00003,\n  4e-8", "é ≤ τ̂ \u2028 \x01\x1f \\ \"",
              "a\n  1e-07", "", "\t0.0000123"]
    obj = {s: [s, {"k": s}] for s in tricky}
    obj["numbers"] = [1e-7, 3.2e-5, {"x: 1e-7": 1e-9}]
    _same(obj)


def test_numpy_values_and_non_finite_floats() -> None:
    obj = {"arr": np.array([1.5, np.nan, np.inf, -2e-7]), "f32": np.float32(0.1), "i64": np.int64(-3),
           "b": np.bool_(True), "f64": np.float64(1e-6), "mat": np.arange(6.0).reshape(2, 3) * 1e-5,
           "nan": math.nan, "inf": -math.inf, "none": None, "tuple": (1, 2.0, "3"), "empty": [], "e": {}}
    text = _same(obj)
    assert json.loads(text)["arr"] == [1.5, None, None, -2e-7]
    assert json.loads(text)["f32"] == float(np.float32(0.1))  # the float32 widened, as .item() does


def test_what_orjson_cannot_take_goes_the_walk() -> None:
    cases = [{"big": 2**70}, {1: "int key"}, {"s": "\udc80"}]
    for obj in cases:
        with pytest.raises((TypeError, ValueError)):
            S.fast_json_text(obj)
    assert S.dump_json(cases[0]) == S.slow_json_text(cases[0])
    assert S.dump_json(cases[1]) == S.slow_json_text(cases[1]) == '{\n  "1": "int key"\n}\n'
    assert S.json_data(cases[0]) == S.walk_json_data(cases[0])
    with pytest.raises(TypeError, match="not JSON serializable"):
        S.dump_json({"set": {1, 2}})  # neither path takes it: the same error as before


def test_reference_classes_are_the_ones_with_reference_fields() -> None:
    marked = {cls for cls in vars(S).values()
              if isinstance(cls, type) and dataclasses.is_dataclass(cls) and cls.__module__ == S.__name__
              and any(f.metadata.get("reference") for f in dataclasses.fields(cls))}
    assert marked == set(S.REFERENCE_CLASSES)


def test_from_json_reads_back_what_was_written(summaries) -> None:
    """--resume and the fleet table read summaries back: the same typed summary, the same text again (the
    type hints resolved once per class, ``Any`` values taken as they are)."""
    for summary in summaries:
        text = summary.to_json()
        back = S.LogSummary.from_json(text)
        assert back.to_json() == text
        assert back == S.LogSummary.from_json(text)
        assert isinstance(back.resets, S.Resets) and isinstance(back.read_report, S.ReadReport)
        joint = next(iter(next(iter(back.observers.values())).joints.values()))
        assert isinstance(joint, S.JointSummary)
        if summary.reference:
            assert back == summary
            assert joint.detection and all(isinstance(v, S.LevelScore) for v in joint.detection.values())


def test_to_json_data_hands_on_what_the_walk_hands_on() -> None:
    """A dataclass holding values orjson does not take (a path, a datetime, a set): to_json_data gives the
    walk's data (they handed on as they are), and without the reference fields when asked."""
    import datetime
    from pathlib import Path

    stamp = datetime.datetime(2026, 1, 2, 3, 4, 5)
    info = S.ReadReport(counters={"a": 1}, warnings=["w"], source="s", info={"path": Path("/x"), "at": stamp})
    data = S.to_json_data(info)
    assert data == S.walk_json_data(info)
    assert data["info"]["path"] == Path("/x") and data["info"]["at"] == stamp
    joint = S.JointSummary(events={"contact": 1}, lead_in_noise=0.5, rmse=1e-7)
    assert S.to_json_data(joint, reference=False) == S.walk_json_data(joint, reference=False) == {
        "events": {"contact": 1}, "lead_in_noise": 0.5}
    assert S.to_json_data(joint)["rmse"] == 1e-7
