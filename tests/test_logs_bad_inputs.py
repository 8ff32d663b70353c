"""Every case of the bad-input corpus (tests/data/make_bad_inputs.py) gives a one-line error naming the
file and the place, or a counted warning — never a crash, never a silent result."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.errors import SampleError
from fto_fmi.logs import open_log
from fto_fmi.logs.velocity import backward_difference
from fto_fmi.pipeline import check_joints
from fto_fmi.robots import Planar2Link

sys.path.insert(0, str(Path(__file__).parent / "data"))
from make_bad_inputs import Case, make_bad_inputs  # noqa: E402

CASE_NAMES = [
    "truncated mcap", "truncated mcap, allowed", "random bytes", "zeroed bytes inside a chunk",
    "wrong schema on the topic", "NaN position", "time going backwards", "duplicate timestamp",
    "a joint missing for a while", "joint names change mid-log", "velocity missing", "effort missing",
    "several JointState topics", "a topic that is not there", "no messages at all",
    "Inf torque in a table", "text in a number column", "torque column missing", "unknown unit",
    "unknown suffix", "CAN frames with wrong DLC", "cycles dropped for wrong DLC", "unknown CAN IDs",
    "CAN error frames", "joint2 frames missing for 50 cycles", "damaged candump line",
    "damaged TRC line (python-can skips it)",
    "DBC lacking a mapped signal", "joint map naming a missing message",
]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Case]:
    cases = make_bad_inputs(tmp_path_factory.mktemp("bad"))
    return {c.name: c for c in cases}


def test_every_case_is_tested(corpus: dict[str, Case]) -> None:
    assert sorted(corpus) == sorted(CASE_NAMES)


@pytest.mark.parametrize("name", CASE_NAMES)
def test_bad_input(corpus: dict[str, Case], name: str) -> None:
    case = corpus[name]
    if case.error is not None:
        with pytest.raises(case.error) as info:
            open_log(case.path, **case.kwargs)  # type: ignore[arg-type]
        message = str(info.value)
        assert "\n" not in message, message
        for fragment in case.fragments:
            assert fragment in message, f"{fragment!r} not in {message!r}"
        return
    samples = open_log(case.path, **case.kwargs)  # type: ignore[arg-type]
    report = samples.meta["read_report"]
    assert case.counter is not None
    assert report[case.counter] > 0, report.as_dict()
    if case.count is not None:
        assert report[case.counter] == case.count, report.as_dict()
    if case.samples is not None:
        assert len(samples) == case.samples
    warnings = " ".join(report.warnings)
    assert case.path.name in warnings
    for fragment in case.fragments:
        assert fragment in warnings, f"{fragment!r} not in {warnings!r}"


def test_truncated_keeps_a_prefix_of_the_clean_record(corpus: dict[str, Case]) -> None:
    good = open_log(corpus["a topic that is not there"].path)
    cut = open_log(corpus["truncated mcap, allowed"].path, allow_truncated=True)
    assert 0 < len(cut) < len(good)
    np.testing.assert_array_equal(cut.q, good.q[: len(cut)])
    np.testing.assert_array_equal(cut.tau, good.tau[: len(cut)])


def test_duplicate_keeps_the_first_sample(corpus: dict[str, Case]) -> None:
    good = open_log(corpus["a topic that is not there"].path)
    dup = open_log(corpus["duplicate timestamp"].path)
    np.testing.assert_array_equal(dup.q, np.delete(good.q, 250, axis=0))


def test_derived_velocity_is_the_backward_difference(corpus: dict[str, Case]) -> None:
    s = open_log(corpus["velocity missing"].path)
    np.testing.assert_array_equal(s.qd, backward_difference(s.t, s.q))
    assert (s.qd[0] == 0).all()


def test_dropped_cycles_are_the_ones_missing_a_joint(corpus: dict[str, Case]) -> None:
    gap = open_log(corpus["joint2 frames missing for 50 cycles"].path)
    good = open_log(corpus["joint map naming a missing message"].path)
    keep = np.r_[0:100, 150:len(good)]
    np.testing.assert_array_equal(gap.t, good.t[keep])
    np.testing.assert_array_equal(gap.q, good.q[keep])
    assert gap.meta["read_report"].info["dropped_cycles_by_joint"] == {"joint2": 50}


def test_joint_names_not_matching_the_robot(tmp_path: Path) -> None:
    from make_bad_inputs import clean_samples

    from fto_fmi.logs import McapWriter, seconds_to_ns

    s = clean_samples(50)
    path = tmp_path / "other_arm.mcap"
    with McapWriter(path) as w:
        w.write_joint_states("/joint_states", seconds_to_ns(s.t), ("shoulder", "elbow"), s.q, s.qd, s.tau)
    samples = open_log(path)
    with pytest.raises(SampleError) as info:
        check_joints(Planar2Link(), samples)
    message = str(info.value)
    assert "other_arm.mcap" in message and "shoulder" in message and "joint1" in message


@pytest.mark.parametrize("suffix", [".mcap", ".csv", ".parquet", ".log", ".asc", ".blf", ".trc"])
def test_damaged_files_never_crash(tmp_path: Path, suffix: str) -> None:
    """Empty, random, cut and bit-flipped versions of a good file: each read gives samples (with any
    damage counted) or one FtoError line — never another exception. Seeded, 12 files per format."""
    from make_bad_inputs import can_cycles, clean_samples

    from fto_fmi.errors import FtoError
    from fto_fmi.logs import McapWriter, write_can_log, write_table

    s = clean_samples(120)
    good = tmp_path / f"good{suffix}"
    if suffix == ".mcap":
        with McapWriter(good, chunk_size=2048) as w:
            w.write_samples(s)
    elif suffix in (".csv", ".parquet"):
        write_table(s, good)
    else:
        write_can_log([f for c in can_cycles(s) for f in c], good)
    data = good.read_bytes()
    rng = np.random.default_rng(sum(map(ord, suffix)))
    for trial in range(12):
        kind = trial % 4
        if kind == 0:
            damaged = b""
        elif kind == 1:
            damaged = rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
        elif kind == 2:
            damaged = data[: int(rng.integers(1, len(data)))]
        else:
            buf = bytearray(data)
            for i in rng.integers(0, len(buf), 16):
                buf[i] = int(rng.integers(0, 256))
            damaged = bytes(buf)
        path = tmp_path / f"damaged{trial}{suffix}"
        path.write_bytes(damaged)
        try:
            open_log(path)
        except FtoError as exc:
            assert "\n" not in str(exc) and path.name in str(exc)
