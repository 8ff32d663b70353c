"""Tables and CAN logs: round trips of every format, agreement between formats of the same run, unit
conversion, effort as current through a joint map, and the shipped sample logs."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cross_machine import assert_close_to_shipped

from fto_fmi.errors import LogError
from fto_fmi.logs import JointMap, McapWriter, log_format, open_log, seconds_to_ns, write_can_log, write_table
from fto_fmi.logs.report import ReadReport
from fto_fmi.logs.velocity import backward_difference, derive_velocity, low_pass
from fto_fmi.samples import JointSamples

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))


def record(n: int = 300) -> JointSamples:
    rng = np.random.default_rng(11)
    t = np.arange(n) * 1e-3 + 0.5
    q = np.cumsum(rng.normal(scale=1e-3, size=(n, 2)), axis=0)
    return JointSamples(t, q, rng.uniform(-7, 7, (n, 2)), rng.uniform(-80, 80, (n, 2)), ("joint1", "joint2"),
                        rng.uniform(-60, 60, (n, 2)), source="rng")


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_round_trip(tmp_path: Path, suffix: str) -> None:
    s = record()
    back = open_log(write_table(s, tmp_path / f"t{suffix}"))
    assert back.joint_names == s.joint_names and back.meta["format"] == "table"
    for name in ("t", "q", "qd", "tau", "tau_ext_ref"):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name), err_msg=name)


def test_csv_plain_headers_degrees_and_no_velocity(tmp_path: Path) -> None:
    path = tmp_path / "deg.csv"
    t = np.arange(5) * 0.01
    deg = np.array([0.0, 1.0, 3.0, 6.0, 10.0])
    lines = ["# recorded by hand", "t,q_a [deg],tau_a,comment"]
    lines += [f"{ti},{d},{2 * d},x" for ti, d in zip(t, deg, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    s = open_log(path)
    np.testing.assert_allclose(s.q[:, 0], deg * math.pi / 180)
    np.testing.assert_array_equal(s.tau[:, 0], 2 * deg)
    np.testing.assert_allclose(s.qd, backward_difference(s.t, s.q))
    report = s.meta["read_report"]
    assert report["velocity_derived"] == 5 and report["ignored_columns"] == 1


def test_low_pass_of_a_constant_is_the_constant_and_smooths_a_step() -> None:
    t = np.arange(200) * 1e-3
    x = np.ones((200, 1))
    np.testing.assert_allclose(low_pass(t, x, 10.0), x)
    step = np.where(t >= 0.05, 1.0, 0.0)[:, None]
    y = low_pass(t, step, 10.0)
    tc = 1 / (2 * math.pi * 10)
    k = int(np.argmin(np.abs(t - (0.05 + tc))))
    assert 0.55 < y[k, 0] < 0.7          # ≈ 1 − 1/e one time constant after the step
    with pytest.raises(Exception, match="cutoff"):
        low_pass(t, x, -1.0)
    rep = ReadReport("x")
    derive_velocity(t, x, rep, cutoff_hz=5.0)
    assert rep["velocity_derived"] == 200 and "5 Hz" in rep.warnings[0]


def _frames(s: JointSamples, t0: float) -> list[object]:
    from fto_fmi.live.protocol import feedback_frames, load_dbc, truth_frames

    db = load_dbc()
    out: list[object] = []
    assert s.tau_ext_ref is not None
    for k in range(len(s)):
        out += truth_frames(db, t0 + s.t[k], s.tau_ext_ref[k])
        out += feedback_frames(db, t0 + s.t[k], s.q[k], s.qd[k], s.tau[k])
    return out


@pytest.fixture(scope="module")
def can_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, JointSamples]:
    s = record()
    frames = _frames(s, 1_767_225_600.0)
    d = tmp_path_factory.mktemp("can")
    out = {"orig": s}
    for suffix in (".log", ".asc", ".blf", ".trc", ".csv"):
        path = d / f"run{suffix}"
        assert write_can_log(frames, path) == len(frames)
        assert log_format(path) == "can"
        out[suffix] = open_log(path)
    return out


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".trc", ".csv"])
def test_can_log_round_trip_within_quantisation(can_logs: dict[str, JointSamples], suffix: str) -> None:
    s, back = can_logs["orig"], can_logs[suffix]
    assert len(back) == len(s) and back.meta["format"] == "can"
    np.testing.assert_allclose(back.t, s.t - s.t[0], atol=1e-9)
    assert back.meta["t0_ns"] == round((1_767_225_600.0 + s.t[0]) * 1e9)
    # half a quantum of the MIT layout: 25/65535 rad, 16/4095 rad/s, 180/4095 N·m; truth int16 × 0.005
    np.testing.assert_allclose(back.q, s.q, atol=25 / 65535 / 2 + 1e-12)
    np.testing.assert_allclose(back.qd, s.qd, atol=16 / 4095 / 2 + 1e-12)
    np.testing.assert_allclose(back.tau, s.tau, atol=180 / 4095 / 2 + 1e-12)
    np.testing.assert_allclose(back.tau_ext_ref, s.tau_ext_ref, atol=0.0025 + 1e-12)
    assert back.meta["read_report"].counters == {}


def test_every_can_format_gives_the_same_samples(can_logs: dict[str, JointSamples]) -> None:
    ref = can_logs[".log"]
    for suffix in (".asc", ".blf", ".trc", ".csv"):
        for name in ("t", "q", "qd", "tau", "tau_ext_ref"):
            np.testing.assert_array_equal(getattr(can_logs[suffix], name), getattr(ref, name))


def test_effort_as_current_through_the_joint_map(tmp_path: Path) -> None:
    s = record(50)
    current = s.tau / (0.1 * 50)   # what a UR-style log records: motor current, A
    path = tmp_path / "ur.mcap"
    with McapWriter(path) as w:
        w.write_joint_states("/joint_states", seconds_to_ns(s.t), ("joint2", "joint1"), s.q[:, ::-1],
                             s.qd[:, ::-1], current[:, ::-1])
    jm = JointMap.from_dict({"joint": [
        {"name": n, "position": {"message": "X", "signal": "p"},
         "effort": {"message": "X", "signal": "i", "kind": "current", "torque_constant": 0.1,
                    "gear_ratio": 50, "sign": -1}} for n in ("joint1", "joint2")]})
    back = open_log(path, joint_map=jm)
    assert back.joint_names == ("joint1", "joint2")
    np.testing.assert_allclose(back.tau, -s.tau, rtol=1e-14)
    np.testing.assert_array_equal(back.q, s.q)
    bad = JointMap.from_dict({"joint": [{"name": "elbow", "position": {"message": "X", "signal": "p"},
                                         "effort": {"message": "X", "signal": "t"}}]})
    with pytest.raises(LogError, match=r"ur.mcap.*\['elbow'\].*joint1"):
        open_log(path, joint_map=bad)


def test_can_csv_and_table_csv_are_told_apart(tmp_path: Path, can_logs: dict[str, JointSamples]) -> None:
    table = write_table(record(5), tmp_path / "table.csv")
    assert log_format(table) == "table"
    with pytest.raises(LogError, match=r"topic= \(--topic\) applies to MCAP"):
        open_log(table, topic="/joint_states")


def _made(out: Path, tool: str, inputs: tuple[Path, ...] = ()) -> Path:
    """Run ``tools/<tool> --dir out`` as a process of its own (``out`` first gets copies of the tool's
    ``inputs``); ``out``."""
    out.mkdir()
    for src in inputs:
        (out / src.name).write_bytes(src.read_bytes())
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / tool), "--dir", str(out)],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=600)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")
    return out


def _not_as_shipped(made: Path, names: list[str]) -> list[str]:
    """The files of ``names`` in ``made`` whose bytes differ from the shipped ones (or are not shipped).

    Why a file made here byte for byte as shipped needs no second run to show the tool is deterministic:
    the shipped file is a run of its own, by another process at another time (another clock, another hash
    seed, usually another machine), so the two runs a determinism check compares are that one and this
    one. A file that differs (floats computed on another CPU, see tests/cross_machine.py) is made a second
    time, here, and the two runs of this machine are compared instead."""
    shipped = ROOT / "logs"
    return [n for n in names if not (shipped / n).is_file() or (made / n).read_bytes() != (shipped / n).read_bytes()]


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sample logs made on this machine, by the tool in a process of its own."""
    return _made(tmp_path_factory.mktemp("regen") / "a", "make_sample_logs.py")


@pytest.fixture(scope="module")
def regenerated_layouts(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The CAN layout logs (ODrive, MIT, CANopen) made on this machine from the shipped DBCs, by the tool in
    a process of its own."""
    return _made(tmp_path_factory.mktemp("regen_layouts") / "a", "make_can_layout_logs.py",
                 tuple(sorted((ROOT / "logs").glob("*.dbc"))))


SHIPPED = ("arm.dbc", "arm_joint_map.toml", "paper.mcap", "paper.log", "paper.csv",
           "collision.mcap", "collision.log", "collision.csv")


def test_the_tool_makes_the_sample_logs_identically_twice(regenerated: Path, tmp_path: Path) -> None:
    """Deterministic on one machine: two runs write the same bytes (seeded noise, no clock, no hash order).
    The runs compared: the shipped file's and this machine's where they are byte for byte the same
    (:func:`_not_as_shipped` says why that suffices); else this machine's and a second one made here, in
    this process (``--only`` those files)."""
    from make_sample_logs import main as make_sample_logs

    a = regenerated
    names = sorted(p.name for p in a.iterdir())
    urdf = ["panda_collision.mcap"] if importlib.util.find_spec("pinocchio") is not None else []
    assert set(names) >= set(SHIPPED) and names == sorted([*SHIPPED, *urdf])
    again = _not_as_shipped(a, names)
    if again:
        b = tmp_path / "b"
        assert make_sample_logs(["--dir", str(b), "--only", ",".join(again)]) == 0
        assert sorted(p.name for p in b.iterdir()) == sorted(again)
        for name in again:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name


def _candump_records(path: Path) -> list[tuple[str, str, str]]:
    """(timestamp text, channel, id#data) of every frame line: the raw integers, no float decoding."""
    out = []
    for line in path.read_text().splitlines():
        stamp, channel, frame = line.split()[:3]
        out.append((stamp, channel, frame))
    return out


def test_shipped_logs_hold_what_the_tool_makes(regenerated: Path) -> None:
    """The shipped logs were made on another CPU: compared for what they hold, not byte for byte
    (``tests/cross_machine.py`` says why and with which tolerance)."""
    made = regenerated
    shipped = ROOT / "logs"
    names = sorted(p.name for p in made.iterdir())
    assert set(names) <= {p.name for p in shipped.iterdir()}
    jm = shipped / "arm_joint_map.toml"
    for name in names:
        ours, theirs = made / name, shipped / name
        if theirs.suffix in (".dbc", ".toml"):   # text written from the package data: no float in it
            assert ours.read_bytes() == theirs.read_bytes(), name
            continue
        if ours.read_bytes() == theirs.read_bytes():   # the same bytes hold the same (read them once: no need)
            continue
        if theirs.suffix == ".log":                 # integer raw values and decimal times: exact
            assert _candump_records(ours) == _candump_records(theirs), name
        a = open_log(ours, joint_map=jm) if theirs.suffix == ".log" else open_log(ours)
        b = open_log(theirs, joint_map=jm) if theirs.suffix == ".log" else open_log(theirs)
        assert a.joint_names == b.joint_names and len(a) == len(b), name
        np.testing.assert_array_equal(a.t, b.t, err_msg=f"{name}: t")   # integer ns / decimal text: exact
        assert (a.tau_ext_ref is None) == (b.tau_ext_ref is None), name
        for field in ("q", "qd", "tau", "tau_ext_ref"):
            if getattr(b, field) is not None:
                assert_close_to_shipped(getattr(a, field), getattr(b, field), f"{name}: {field}")
        assert a.meta.get("mcap_metadata") == b.meta.get("mcap_metadata"), name
    assert sum((shipped / n).stat().st_size for n in names) < 10e6


LAYOUT_LOGS = ("odrive_collision.log", "mit_collision.blf", "canopen_collision.asc")


def _frames_of(path: Path) -> list[tuple[float, int, bool, bool, bytes]]:
    import can

    return [(m.timestamp, m.arbitration_id, m.is_extended_id, m.is_fd, bytes(m.data))
            for m in can.LogReader(str(path))]


def test_can_layout_logs_are_made_identically_and_shipped_as_made(regenerated_layouts: Path, tmp_path: Path) -> None:
    """Twice the same bytes on this machine; the shipped ones hold the same frames: IDs, raw integer payloads
    and times exactly (integers quantised from the simulation, see tests/cross_machine.py). A log made here
    byte for byte as shipped is both (:func:`_not_as_shipped`); one that is not is compared frame by frame
    with the shipped one and made a second time, here, in this process, for the bytes."""
    import make_can_layout_logs

    a = regenerated_layouts
    again = _not_as_shipped(a, list(LAYOUT_LOGS))
    if again:
        b = tmp_path / "b"
        b.mkdir()
        for src in sorted((ROOT / "logs").glob("*.dbc")):
            (b / src.name).write_bytes(src.read_bytes())
        assert make_can_layout_logs.main(["--dir", str(b)]) == 0
    for name in again:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
        assert _frames_of(a / name) == _frames_of(ROOT / "logs" / name), name


@pytest.mark.parametrize("scenario", ["paper", "collision"])
def test_shipped_formats_agree_with_the_simulation(scenario: str) -> None:
    from fto_fmi.sim import get_scenario

    sim = get_scenario(scenario).run(seed=0).samples
    mcap, csv = open_log(ROOT / "logs" / f"{scenario}.mcap"), open_log(ROOT / "logs" / f"{scenario}.csv")
    can = open_log(ROOT / "logs" / f"{scenario}.log", joint_map=ROOT / "logs" / "arm_joint_map.toml")
    for s in (mcap, csv):
        np.testing.assert_allclose(s.t, sim.t, atol=1e-12)
        for name in ("q", "qd", "tau", "tau_ext_ref"):   # shipped from another CPU: within the tolerance
            assert_close_to_shipped(getattr(sim, name), getattr(s, name), f"{scenario} {name}")
    np.testing.assert_allclose(can.t, sim.t, atol=1e-9)
    np.testing.assert_allclose(can.q, sim.q, atol=25 / 65535 / 2 + 1e-12)
    np.testing.assert_allclose(can.tau_ext_ref, sim.tau_ext_ref, atol=0.0025 + 1e-12)
    assert mcap.meta["mcap_metadata"]["scenario"]["name"] == scenario


def test_long_mcap_is_continuous(tmp_path: Path) -> None:
    from make_sample_logs import write_long_mcap

    path = tmp_path / "long.mcap"
    assert write_long_mcap(path, 9000) == 9000
    s = open_log(path)
    assert len(s) == 9000
    np.testing.assert_allclose(np.diff(s.t), 1e-3, atol=1e-9)
    assert np.abs(np.diff(s.q, axis=0)).max() < 0.01   # forth and back join without a jump


def test_gzipped_candump_reads_like_the_plain_one(tmp_path: Path) -> None:
    import gzip

    s = record(40)
    plain = tmp_path / "run.log"
    write_can_log(_frames(s, 1_767_225_600.0), plain)
    packed = tmp_path / "run.log.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    assert log_format(packed) == "can"
    a, b = open_log(plain), open_log(packed)
    for name in ("t", "q", "qd", "tau", "tau_ext_ref"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_a_few_missing_truth_frames_are_bridged_many_drop_the_reference(tmp_path: Path) -> None:
    s = record(400)
    frames = _frames(s, 1_767_225_600.0)             # per cycle: truth, joint1, joint2
    few = [f for i, f in enumerate(frames) if not (i % 3 == 0 and i // 3 in (200, 201))]
    write_can_log(few, tmp_path / "few.log")
    a = open_log(tmp_path / "few.log")
    write_can_log(frames, tmp_path / "full.log")
    full = open_log(tmp_path / "full.log")
    assert a.meta["read_report"]["reference_interpolated"] == 2
    mid = (full.tau_ext_ref[199] + (full.tau_ext_ref[202] - full.tau_ext_ref[199]) / 3)
    np.testing.assert_allclose(a.tau_ext_ref[200], mid, atol=1e-12)
    np.testing.assert_array_equal(np.delete(a.tau_ext_ref, [200, 201], 0),
                                  np.delete(full.tau_ext_ref, [200, 201], 0))
    many = [f for i, f in enumerate(frames) if not (i % 3 == 0 and i // 3 % 2)]
    write_can_log(many, tmp_path / "many.log")
    b = open_log(tmp_path / "many.log")
    assert b.tau_ext_ref is None and b.meta["read_report"]["reference_missing"] == 1


def test_joint_map_scales_a_derived_velocity_like_the_position(tmp_path: Path) -> None:
    s = record(60)
    path = tmp_path / "deg.mcap"
    with McapWriter(path) as w:   # positions in degrees, no velocity
        w.write_joint_states("/joint_states", seconds_to_ns(s.t), s.joint_names, np.degrees(s.q), None, s.tau)
    jm = JointMap.from_dict({"joint": [
        {"name": n, "position": {"message": "X", "signal": "p", "scale": math.pi / 180, "offset": 0.25},
         "effort": {"message": "X", "signal": "t"}} for n in s.joint_names]})
    for cutoff in (None, 20.0):
        back = open_log(path, joint_map=jm, cutoff_hz=cutoff)
        np.testing.assert_allclose(back.q, s.q + 0.25, atol=1e-12)
        direct = derive_velocity(back.t, back.q, cutoff_hz=cutoff)
        np.testing.assert_allclose(back.qd, direct, rtol=1e-9, atol=1e-9)
