"""The chunked analysis (fto_fmi.analysis.chunked) gives what the in-memory path gives, on a log both can
do: 50 000 samples in chunks of 7 000 (and of 313, fewer than the 0.5 s lead-in), with gaps whose reset
falls inside a chunk, on a chunk boundary and whose re-settling span crosses one, a duplicate time stamp on
a boundary, a velocity recorded frozen (replaced by the backward difference across the boundaries), and
reference episodes and events spanning boundaries.

Estimates, events, episodes, thresholds, counters, warnings and the CSV text are identical; the summary's
floats agree to 1e-9 relative (RMSE and noise σ are running sums there, NumPy sums pairwise).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.analysis import AnalyzeOptions, analyze_log
from fto_fmi.analysis.chunked import analyze_chunked
from fto_fmi.errors import FtoError, LogError
from fto_fmi.logs import McapWriter, seconds_to_ns
from fto_fmi.logs.mcap_chunks import ChunkedUnsupported, plan_record, sample_chunks
from fto_fmi.plausibility import findings_from_aggregates, record_findings
from fto_fmi.sim import paper_scenario

N = 50_000
ROWS = 7_000
T0_NS = 1_767_225_600 * 1_000_000_000
#: (index of the first sample after the gap, its length in s): inside chunk 0 with the re-settling span
#: across the 7000 boundary, exactly on the 14000 boundary, inside chunk 5
GAPS = ((6_990, 0.02), (14_000, 0.03), (35_001, 0.5))
DUPLICATE = 28_000  #: a message repeating the stamp of the one before, on the 4 x 7000 boundary


def _record() -> tuple[np.ndarray, ...]:
    """t (s), q, qd, tau, ref of N samples: the paper motion forth and back, repeated, with the gaps."""
    forth = paper_scenario()
    back = replace(forth, name="back", q_start=forth.q_end, q_end=forth.q_start)
    runs = [sc.run(seed=3).samples for sc in (forth, back)]
    parts = []
    while sum(len(p[0]) for p in parts) < N:
        s = runs[len(parts) % 2]
        parts.append((s.q[:-1], s.qd[:-1], s.tau[:-1], s.tau_ext_ref[:-1]))
    q, qd, tau, ref = (np.concatenate([p[i] for p in parts])[:N] for i in range(4))
    dt = forth.dt
    t = np.arange(N) * dt
    for k, length in GAPS:
        t[k:] += length
    qd = qd.copy()
    qd[:, 1] = 0.0  # a velocity recorded frozen while the joint moves: replaced by the backward difference
    return t, q, qd, tau, ref


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The record as an MCAP (JointState + ground truth in blocks, as a recorder writes them)."""
    t, q, qd, tau, ref = _record()
    # the duplicate: message DUPLICATE repeats the stamp and values of the message before it
    idx = np.insert(np.arange(N), DUPLICATE, DUPLICATE - 1)
    t_ns = seconds_to_ns(t[idx], T0_NS)
    names = ("joint1", "joint2")
    path = tmp_path_factory.mktemp("chunked") / "long.mcap"
    with McapWriter(path, chunk_size=1 << 18) as w:
        for a in range(0, idx.size, 4_096):
            sl = idx[a:a + 4_096]
            w.write_joint_states("/joint_states", t_ns[a:a + 4_096], names, q[sl], qd[sl], tau[sl])
            w.write_joint_states("/ground_truth/tau_ext", t_ns[a:a + 4_096], names, np.zeros((sl.size, 0)), None,
                                 ref[sl])
    return path


def _close(a: object, b: object, where: str = "") -> None:
    """a == b, floats to 1e-9 relative (NaN equal NaN); every difference named by its path."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert set(a) == set(b), f"{where}: keys {sorted(set(a) ^ set(b))}"
        for k in a:
            _close(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{where}: {len(a)} vs {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15), \
            f"{where}: {a!r} vs {b!r}"
    else:
        assert a == b, f"{where}: {a!r} vs {b!r}"


@pytest.fixture(scope="module")
def both(log: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """OUT folders of the same log analysed in memory and in chunks of 7000 and 313 samples."""
    out = {}
    for label, mode, rows in (("memory", "never", ROWS), ("chunks", "always", ROWS), ("small", "always", 313)):
        opts = AnalyzeOptions(plots=False, report=False, chunked=mode, chunk_rows=rows)
        root = tmp_path_factory.mktemp(label)
        analyze_log(log, root, "long", opts)
        out[label] = root / "long"
    return out


def _summary(folder: Path) -> dict:
    data = json.loads((folder / "summary.json").read_text())
    data.pop("options_fingerprint")  # the options differ in --chunked only
    return data


@pytest.mark.parametrize("label", ["chunks", "small"])
def test_chunked_summary_equals_in_memory(both: dict[str, Path], label: str) -> None:
    mem, chk = _summary(both["memory"]), _summary(both[label])
    _close(mem, chk)
    # the record really has what the boundaries must carry
    counters = mem["read_report"]["counters"]
    assert counters["gaps"] == len(GAPS) and counters["duplicate_timestamps"] == 1
    assert counters["velocity_frozen"] == 1
    assert [r["sample"] for r in mem["resets"]["at"]] == [k for k, _ in GAPS]
    warnings = "\n".join(mem["read_report"]["warnings"])
    assert f"first at message of /joint_states, index {DUPLICATE}" in warnings
    assert "(sample 14000)" in warnings and "velocity of joint2 is frozen" in warnings


@pytest.mark.parametrize("label", ["chunks", "small"])
def test_chunked_tables_and_events_are_identical(both: dict[str, Path], label: str) -> None:
    for name in ("estimates.csv", "events.csv"):
        assert (both["memory"] / name).read_bytes() == (both[label] / name).read_bytes(), name
    import pyarrow.parquet as pq

    assert pq.read_table(both["memory"] / "estimates.parquet").equals(pq.read_table(both[label] / "estimates.parquet"))


def test_events_and_episodes_span_chunk_boundaries(both: dict[str, Path]) -> None:
    """The fixture proves something: events and reference episodes are on across a 7000 boundary."""
    s = _summary(both["memory"])
    t = np.loadtxt(both["memory"] / "estimates.csv", delimiter=",", skiprows=1, usecols=0)
    bounds = t[np.arange(ROWS, t.size, ROWS)]
    events = np.genfromtxt(both["memory"] / "events.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    across = [(a, b) for a, b in zip(events["onset_s"], events["end_s"], strict=True)
              if np.any((bounds > a) & (bounds < b))]
    assert across, "no event spans a chunk boundary"
    eps = s["reference_episodes"]
    assert any(np.any((bounds > e["onset"]) & (bounds < (e["end"] or np.inf))) for e in eps)
    assert sum(s["observers"][o]["events_total"] for o in s["observers"]) == events.size


def _messages(path: Path) -> list[tuple[int, int, bytes]]:
    """Every message of an MCAP file (channel id, log time, data), sorted."""
    from fto_fmi.logs.mcap_scan import McapScanner, MessageBatch

    out = []
    for item in McapScanner(path):
        if isinstance(item, MessageBatch):
            out += [(int(c), int(t), item.payload(i)) for i, (c, t) in enumerate(zip(item.channel_ids, item.log_times,
                                                                                     strict=True))]
    return sorted(out)


def _counts(path: Path) -> dict[str, int]:
    """Topic → messages, from the summary through the mcap library's reader (it checks the file's index)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    return {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}


def test_chunked_overlay_holds_the_same_messages(both: dict[str, Path], log: Path) -> None:
    mem, chk = both["memory"] / "overlay.mcap", both["chunks"] / "overlay.mcap"
    assert _counts(mem) == _counts(chk)
    counts = _counts(chk)
    assert counts["/joint_states"] == N + 1  # the input copied whole, the duplicate too
    assert counts["/fto/FTO/tau_ext"] == N and counts["/fto/events"] > 0
    assert _messages(mem) == _messages(chk)


def test_sample_chunks_cover_the_record_once(log: Path) -> None:
    plan = plan_record(log)
    chunks = list(sample_chunks(plan, ROWS))
    assert [c.start for c in chunks] == list(range(0, N, ROWS))
    assert sum(len(c) for c in chunks) == plan.n == N
    t = np.concatenate([c.t for c in chunks])
    assert (np.diff(t) > 0).all()
    resets = np.concatenate([c.resets + c.start for c in chunks])
    assert resets.tolist() == [k for k, _ in GAPS]
    assert plan.report["gaps"] == len(GAPS)


def test_aggregate_findings_equal_record_findings() -> None:
    """The chunked reader's plausibility rules from aggregates say what record_findings says on arrays."""
    rng = np.random.default_rng(1)
    n = 400
    t = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, n))
    q = np.cumsum(rng.standard_normal((n, 4)) * 1e-2, axis=0)
    q[:, 1] += 7.0                    # beyond a turn: position_out_of_range
    q[:, 2] = 0.3                     # frozen position while its velocity moves: position_frozen
    qd = rng.standard_normal((n, 4))
    qd[:, 0] = 0.0                    # frozen velocity while the joint moves
    tau = rng.standard_normal((n, 4))
    tau[:, 3] = 1.5                   # frozen effort on one joint
    names = ["a", "b", "c", "d"]
    dt = np.diff(t)
    got = findings_from_aggregates(
        n_rows=n, median_dt=float(np.median(dt)), span=np.ptp(q, axis=0),
        travel=np.sum(np.abs(qd[1:]) * dt[:, None], axis=0),
        frozen=tuple(np.all(x == x[:1], axis=0) for x in (q, qd, tau)),
        first=(q[0], qd[0], tau[0]), peak=np.abs(q).max(axis=0), names=names, velocity_recorded=True)
    want = record_findings(t, q, qd, tau, names)
    assert got == want and {f.key for f in want} == {"position_out_of_range", "position_frozen", "velocity_frozen",
                                                     "effort_frozen"}


def test_forced_chunked_refuses_what_it_cannot_do(tmp_path: Path, log: Path) -> None:
    from fto_fmi.logs import write_table
    from fto_fmi.samples import JointSamples

    s = JointSamples(np.arange(100) * 1e-3, np.zeros((100, 2)), np.zeros((100, 2)), np.zeros((100, 2)), ("j1", "j2"))
    csv = tmp_path / "log.csv"
    write_table(s, csv)
    with pytest.raises(FtoError, match=r"--chunked always: the chunked analysis reads single MCAP files only; "
                                       r"analyse it in memory \(--in-memory\)"):
        analyze_log(csv, tmp_path / "out", "x", AnalyzeOptions(plots=False, chunked="always"))
    with pytest.raises(FtoError, match=r"does not crop \(--start, --end\)"):
        analyze_log(log, tmp_path / "out", "x", AnalyzeOptions(plots=False, chunked="always", start=1.0))
    assert not (tmp_path / "out" / "x").exists()
    # a record without velocity: the derived velocity's filter needs the whole record
    no_vel = tmp_path / "novel.mcap"
    with McapWriter(no_vel) as w:
        w.write_joint_states("/joint_states", seconds_to_ns(np.arange(200) * 1e-3, T0_NS), ("j1", "j2"),
                             np.zeros((200, 2)), None, np.zeros((200, 2)))
    with pytest.raises(ChunkedUnsupported, match=r"has no joint velocity .*--in-memory"):
        plan_record(no_vel)
    assert isinstance(ChunkedUnsupported("x"), LogError)


def test_chunked_without_reference_and_plots_asked(tmp_path: Path) -> None:
    """No ground truth, figures asked for: the same events and estimates; the figures' absence is a counted
    warning, not a silent gap."""
    t, q, qd, tau, _ref = _record()
    path = tmp_path / "noref.mcap"
    with McapWriter(path) as w:
        w.write_joint_states("/joint_states", seconds_to_ns(t[:9_000], T0_NS), ("joint1", "joint2"), q[:9_000],
                             qd[:9_000], tau[:9_000])
    opts = AnalyzeOptions(plots=True, report=False, overlay=False, parquet=False, chunk_rows=2_000)
    mem = analyze_log(path, tmp_path / "m", "x", replace(opts, plots=False, chunked="never"))
    res, files = analyze_chunked(path, _mkdir(tmp_path / "c"), replace(opts, chunked="always"))
    assert files == ["estimates.csv", "events.csv"]
    assert (tmp_path / "m" / "x" / "estimates.csv").read_bytes() == (tmp_path / "c" / "estimates.csv").read_bytes()
    assert (tmp_path / "m" / "x" / "events.csv").read_bytes() == (tmp_path / "c" / "events.csv").read_bytes()
    assert res.summary.read_report.counters["figures_left_out"] == 1
    assert mem.reference is False and res.summary.reference is False


def _mkdir(p: Path) -> Path:
    p.mkdir(parents=True)
    return p


def test_cli_chunked_options(tmp_path: Path, log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fto_fmi.cli import main

    rc = main(["analyze", str(log), "--out", str(tmp_path), "--chunked", "always", "--chunk-rows", "20000",
               "--no-plots", "--no-report", "--no-overlay", "--observer", "fto"])
    assert rc == 0
    summary = json.loads((tmp_path / "long" / "summary.json").read_text())
    assert summary["samples"] == N
    assert main(["analyze", str(log), "--out", str(tmp_path), "--chunk-rows", "5"]) == 2
    assert "--chunk-rows must be >= 100 samples, got 5" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["zero_prefix", "backwards_stamps", "all_zero"])
def test_chunked_clock_rules_equal_in_memory(tmp_path: Path, case: str) -> None:
    """The clock rules decided on the survey, as the whole-record reader decides them: a prefix of zero
    stamps dropped (the survey run again without it), stamps going backwards or all zero → the log time."""
    s = paper_scenario().run(seed=1).samples
    logs = seconds_to_ns(s.t, T0_NS)
    stamps = logs.copy()
    if case == "zero_prefix":
        stamps[:3] = 0
    elif case == "backwards_stamps":
        stamps[1_500:] -= 10**9
    else:
        stamps[:] = 0
    path = tmp_path / "clock.mcap"
    with McapWriter(path, chunk_size=1 << 16) as w:
        w.write_joint_states("/joint_states", stamps, s.joint_names, s.q, s.qd, s.tau, log_times_ns=logs)
    out = {}
    for mode in ("never", "always"):
        analyze_log(path, tmp_path / mode, "x", AnalyzeOptions(plots=False, report=False, overlay=False,
                                                               chunked=mode, chunk_rows=700))
        out[mode] = _summary(tmp_path / mode / "x"), (tmp_path / mode / "x" / "estimates.csv").read_bytes()
    _close(out["never"][0], out["always"][0])
    assert out["never"][1] == out["always"][1]
    key = "stamp_prefix_dropped" if case == "zero_prefix" else "log_time_used:/joint_states"
    assert out["always"][0]["read_report"]["counters"][key] == (3 if case == "zero_prefix" else 1)


@pytest.mark.parametrize("compression", [None, "message"])
def test_a_rosbags_written_bag_reads_in_chunks_as_in_memory(tmp_path: Path, paper_run, compression) -> None:
    """The chunked reader on an MCAP written by rosbags' rosbag2 writer (not the project's own): the same
    tables, events and summary as the in-memory analysis of that file."""
    from rosbag_support import write_bag

    bag = write_bag(tmp_path / "bag", paper_run.samples, storage="mcap", compression=compression)
    (mcap,) = bag.glob("*.mcap")
    out = {}
    for mode in ("never", "always"):
        opts = AnalyzeOptions(plots=False, report=False, chunked=mode, chunk_rows=700)
        analyze_log(mcap, tmp_path / mode, "bag", opts)
        out[mode] = tmp_path / mode / "bag"
    for name in ("estimates.csv", "events.csv"):
        assert (out["never"] / name).read_bytes() == (out["always"] / name).read_bytes(), name
    mem, chk = _summary(out["never"]), _summary(out["always"])
    _close(mem, chk)
    assert mem["samples"] == len(paper_run.samples)
