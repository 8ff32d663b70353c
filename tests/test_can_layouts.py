"""The three actuator layouts (ODrive CANSimple, MIT-mode shared-ID replies, CANopen CiA 402 after SYNC):
their logs analyse to the MCAP result within quantisation; one lost frame costs < 0.5 % of RMSE;
multiplexed messages, standard vs extended IDs, CAN FD, node addressing; what ``info`` tells."""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from fto_fmi.analysis import AnalyzeOptions, run_analysis
from fto_fmi.can.assembler import CycleAssembler
from fto_fmi.can.describe import describe_can_log
from fto_fmi.can.joint_map import JointMap
from fto_fmi.cli import main
from fto_fmi.errors import LogError
from fto_fmi.logs import open_log
from fto_fmi.logs.canlog import read_can_log
from fto_fmi.samples import JointSamples

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "logs"
sys.path.insert(0, str(ROOT / "tools"))
import make_can_layout_logs as layouts  # noqa: E402

#: layout → (log, joint map, quantum of q [rad], q̇ [rad/s], τ [N·m]) — the DBC's resolution at the joint
LAYOUT = {
    "odrive": ("odrive_collision.log", "odrive_joint_map.toml", 1e-6, 1e-6, 1e-6),   # float32: ~1e-7 relative
    "mit": ("mit_collision.blf", "mit_joint_map.toml", 25 / 65535, 100 / 4095, 80 / 4095 * 0.105 * 9),
    "canopen": ("canopen_collision.asc", "canopen_joint_map.toml", 2 * math.pi / (2**17 * 50),
                2 * math.pi / (2**17 * 50), 0.025),
}
OPTIONS = AnalyzeOptions(observers=("FTO",), backend="core")


def _rmse(samples) -> np.ndarray:  # noqa: ANN001
    """FTO RMSE per joint against the reference, N·m, as ``analyze`` reports it."""
    from fto_fmi.metrics import rmse

    est = run_analysis(samples, OPTIONS).estimates
    return np.asarray(rmse(est.tau_ext["FTO"], est.samples.tau_ext_ref))


@pytest.fixture(scope="module")
def mcap_rmse() -> np.ndarray:
    return _rmse(open_log(LOGS / "collision.mcap"))


@pytest.fixture(scope="module")
def sim() -> tuple[np.ndarray, ...]:
    return layouts.simulated_run()


@pytest.fixture(scope="module")
def read_once() -> Callable[[Path, Path], JointSamples]:
    """``read_can_log(log, joint_map=map_file)``, once per log content and map in this module: a log written
    here with the bytes of a shipped one (the clean ODrive capture is ``odrive_collision.log``) reads as it
    (the samples are only read, never changed, by the tests)."""
    seen: dict[tuple[str, str], JointSamples] = {}

    def read(log: Path, map_file: Path) -> JointSamples:
        key = (hashlib.sha256(log.read_bytes()).hexdigest(), str(map_file))
        if key not in seen:
            seen[key] = read_can_log(log, joint_map=map_file)
        return seen[key]

    return read


@pytest.mark.parametrize("layout", list(LAYOUT))
def test_layout_log_gives_the_simulated_samples_and_the_mcap_result(layout: str, sim, mcap_rmse,  # noqa: ANN001
                                                                   read_once) -> None:  # noqa: ANN001
    """Samples = the simulated arm's values within the layout's quantum (half a step; float32 for ODrive),
    sample times on the 1 ms ticks; FTO RMSE within 4 % of the MCAP's (measured: ODrive and CANopen equal
    to 4 digits, MIT +3 % from its 0.024 rad/s velocity step)."""
    log, jm, dq, dqd, dtau = LAYOUT[layout]
    s = read_once(LOGS / log, LOGS / jm)
    t, q, qd, tau, tau_d = sim
    assert len(s) == len(t) and s.meta["read_report"].counters == {}
    assert s.meta["t0_ns"] == layouts.T0 * 10**9
    np.testing.assert_allclose(s.t, t, atol=1e-9)
    np.testing.assert_allclose(s.q, q, atol=dq / 2 + 1e-6 * np.abs(q).max())
    np.testing.assert_allclose(s.qd, qd, atol=dqd / 2 + 1e-6)
    np.testing.assert_allclose(s.tau, tau, atol=dtau / 2 + 1e-5)
    assert s.tau_ext_ref is not None
    np.testing.assert_allclose(s.tau_ext_ref, tau_d, atol=0.0025 + 1e-12)
    rmse = _rmse(s)
    np.testing.assert_allclose(rmse, mcap_rmse, rtol=0.04)


@pytest.mark.parametrize("layout,lost", [("odrive", "enc1"), ("arm", "fb1")])
def test_one_lost_frame_costs_less_than_half_a_percent_of_rmse(tmp_path: Path, sim, layout: str,  # noqa: ANN001
                                                               lost: str, read_once) -> None:  # noqa: ANN001
    """Issue 10's case: one Get_Encoder_Estimates of axis 0 lost at t = 1.921 s (and one arm feedback
    frame): that tick is dropped and counted, no later tick is mixed, and the RMSE stays within 0.5 %."""
    t, q, qd, tau, tau_d = sim
    jm_file = LOGS / ("odrive_joint_map.toml" if layout == "odrive" else "arm_joint_map.toml")
    k_lost = int(round(1.921 / 1e-3))
    sent: list[tuple[int, str]] = []   # (tick, frame name) of every frame, in order (``drop`` sees each one)
    clean = layouts.layout_frames(layout, t, q, qd, tau, tau_d, drop=lambda k, nm: sent.append((k, nm)) or False)
    assert len(sent) == len(clean)
    i_lost = sent.index((k_lost, lost))
    damaged = clean[:i_lost] + clean[i_lost + 1:]   # the same capture with that one frame lost on the bus
    paths = []
    for name, frames in (("clean", clean), ("lost", damaged)):
        paths.append(tmp_path / f"{name}.log")
        layouts.write_log(frames, paths[-1])
    a, b = (read_once(p, jm_file) for p in paths)
    assert len(b) == len(a) - 1 and b.meta["read_report"]["dropped_cycles"] == 1
    assert b.meta["read_report"].info["dropped_cycles_by_joint"] == {"joint1": 1}
    keep = np.round(a.t / 1e-3).astype(int) != k_lost
    np.testing.assert_array_equal(b.q, a.q[keep])         # every other sample exactly as in the clean log
    np.testing.assert_array_equal(b.tau, a.tau[keep])
    ra, rb = _rmse(a), _rmse(b)
    assert np.all(np.abs(rb - ra) <= 0.005 * ra), (ra, rb)


def test_multiplexed_replies_unmapped_motor_and_undecodable_mux_are_counted() -> None:
    """MIT replies on one ID: the joint map names position_2 (mux 2); a reply of motor 3 (in the DBC, not in
    the map) is unused, one of motor 9 (no such multiplexer value) cannot be decoded: both counted."""
    jm = JointMap.load(LOGS / "mit_joint_map.toml")
    db = jm.load_dbc()
    frames = list(can.LogReader(str(LOGS / "mit_collision.blf")))[:300]
    m = db.get_message_by_name("MIT_REPLY")
    other = m.encode({"motor_id": 3, "position_3": 1.0, "velocity_3": 0.0, "current_3": 0.0, "temperature_3": 30,
                      "error_3": 0})
    extra = [can.Message(timestamp=frames[10].timestamp + 1e-5, arbitration_id=0, data=other, is_extended_id=False),
             can.Message(timestamp=frames[20].timestamp + 1e-5, arbitration_id=0,
                         data=bytes([9]) + other[1:], is_extended_id=False)]
    asm = CycleAssembler(jm, db)
    out = []
    for f in sorted(frames + extra, key=lambda f: f.timestamp):
        out += asm.feed(f)
    out += asm.flush()
    assert len(out) == 100 and asm.counters.unused_frames == 1 and asm.counters.decode_errors == 1
    with pytest.raises(LogError, match=r"position_2 is multiplexed under \[2\], not 1"):
        bad = replace(jm.joints[1], position=replace(jm.joints[1].position, mux=1))
        replace(jm, joints=(jm.joints[0], bad)).validate(db)


DUAL_DBC = """VERSION ""
BU_: DRIVE HOST
BO_ 257 STD_STATE: 8 DRIVE
 SG_ pos : 0|32@1- (1,0) [0|0] "rad" HOST
 SG_ tq : 32|32@1- (1,0) [0|0] "N.m" HOST
BO_ 2147483905 EXT_STATE: 8 DRIVE
 SG_ pos : 0|32@1- (1,0) [0|0] "rad" HOST
 SG_ tq : 32|32@1- (1,0) [0|0] "N.m" HOST
BO_ 258 FD_STATE: 16 DRIVE
 SG_ pos : 0|32@1- (1,0) [0|0] "rad" HOST
 SG_ tq : 64|32@1- (1,0) [0|0] "N.m" HOST
SIG_VALTYPE_ 257 pos : 1;
SIG_VALTYPE_ 257 tq : 1;
SIG_VALTYPE_ 2147483905 pos : 1;
SIG_VALTYPE_ 2147483905 tq : 1;
SIG_VALTYPE_ 258 pos : 1;
SIG_VALTYPE_ 258 tq : 1;
"""


def _dual(tmp_path: Path, message: str) -> tuple[JointMap, Path]:
    dbc = tmp_path / "dual.dbc"
    dbc.write_text(DUAL_DBC)
    jm_path = tmp_path / "map.toml"
    jm_path.write_text(f'dbc = "dual.dbc"\n[sampling]\nmode = "time"\n[[joint]]\nname = "a"\n'
                       f'position = {{ message = {message}, signal = "pos" }}\n'
                       f'effort = {{ message = {message}, signal = "tq" }}\n')
    return JointMap.load(jm_path), jm_path


def _frames(db, name: str, n: int, value: float, *, extended: bool, fd: bool = False,  # noqa: ANN001
            t0: float = 1_767_225_600.0) -> list[can.Message]:
    m = db.get_message_by_name(name)
    return [can.Message(timestamp=round(t0 + k * 1e-3, 6), arbitration_id=m.frame_id, is_extended_id=extended,
                        is_fd=fd, data=m.encode({"pos": value + k * 1e-3, "tq": -value}), dlc=m.length)
            for k in range(n)]


@pytest.mark.parametrize("message", ['"EXT_STATE"', "0x101, extended = true"])
def test_extended_and_standard_0x101_are_kept_apart(tmp_path: Path, message: str) -> None:
    """A standard 0x101 and an extended 0x101 on one bus: the map's extended one is decoded, the standard
    one is unused; an extended 0x102 (the DBC has only a standard 0x102 FD message) is unknown; info lists
    the two 0x101 separately with their own message names; a candump log keeps them apart too."""
    jm, jm_path = _dual(tmp_path, message)
    db = jm.load_dbc()
    ext = _frames(db, "EXT_STATE", 50, 1.0, extended=True)
    std = _frames(db, "STD_STATE", 50, 5.0, extended=False, t0=1_767_225_600.0003)
    stray = [replace_id(f, 0x102, True) for f in _frames(db, "STD_STATE", 5, 9.0, extended=True,
                                                          t0=1_767_225_600.0006)]
    log = tmp_path / "dual.log"
    layouts.write_log(sorted(ext + std + stray, key=lambda f: f.timestamp), log)
    s = read_can_log(log, joint_map=jm)
    assert len(s) == 50 and np.allclose(s.q[:, 0], 1.0 + np.arange(50) * 1e-3) and np.allclose(s.tau, -1.0)
    rep = s.meta["read_report"]
    assert rep["unused_frames"] == 50 and rep["unknown_ids"] == 5
    info = describe_can_log(log, jm_path)
    rows = {(r["id"], r["extended"]): r for r in info["ids"]}
    assert rows[("0x101", False)]["message"] == "STD_STATE" and rows[("0x101", False)]["used_by"] == []
    assert rows[("0x00000101x", True)]["message"] == "EXT_STATE"
    assert rows[("0x00000101x", True)]["used_by"] == ["a position", "a effort"]
    assert rows[("0x00000102x", True)]["message"] is None
    assert info["unknown_frames"] == 5 and info["unknown_ids"] == ["0x00000102x"] and info["unused_frames"] == 50


def replace_id(msg: can.Message, frame_id: int, extended: bool) -> can.Message:
    return can.Message(timestamp=msg.timestamp, arbitration_id=frame_id, is_extended_id=extended, data=msg.data,
                       dlc=msg.dlc)


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc"])
def test_can_fd_frames_are_read_and_shown(tmp_path: Path, suffix: str) -> None:
    jm, jm_path = _dual(tmp_path, '"FD_STATE"')
    frames = _frames(jm.load_dbc(), "FD_STATE", 40, 2.0, extended=False, fd=True)
    log = tmp_path / f"fd{suffix}"
    layouts.write_log(frames, log)
    s = read_can_log(log, joint_map=jm)
    assert len(s) == 40 and np.allclose(s.q[:, 0], 2.0 + np.arange(40) * 1e-3)
    info = describe_can_log(log, jm_path)
    assert info["fd_frames"] == 40 and info["ids"][0]["fd"] and info["ids"][0]["dlc"] == [16]


def test_node_addressing_uses_the_protocols_dbc_unedited(tmp_path: Path) -> None:
    """The ODrive map places node-0 DBC messages at nodes 10 and 11 (0x149 …); a node whose ID falls outside
    the 11-bit range is refused; an ID offset places a message too."""
    jm = JointMap.load(LOGS / "odrive_joint_map.toml")
    db = jm.load_dbc()
    ids = {r.source.frame_id for r in jm.resolve(db)}
    assert ids == {0x149, 0x154, 0x169, 0x174, 0x7E0}
    assert all(m.frame_id < 0x20 or m.name == "FORCE_TRUTH" for m in db.messages)   # the DBC lists node 0
    far = replace(jm.joints[0], position=replace(jm.joints[0].position, node=70))
    with pytest.raises(LogError, match=r"at node 70, offset 0 has ID 0x8C9, outside the standard range"):
        replace(jm, joints=(far, jm.joints[1])).validate(db)
    shifted = replace(jm.joints[0], position=replace(jm.joints[0].position, node=None, id_offset=0x149 - 0x009))
    pos = replace(jm, joints=(shifted, jm.joints[1])).resolve(db)[0]
    assert pos.source.frame_id == 0x149


def test_info_tells_what_a_joint_map_needs(capsys: pytest.CaptureFixture[str]) -> None:
    """Per ID: kind, count, rate, DBC message (at its node), which joint-map fields use it; unknown = not in
    the DBC, counted the same by info and by the reader; absolute times."""
    assert main(["info", str(LOGS / "odrive_collision.log"), "--joint-map", str(LOGS / "odrive_joint_map.toml"),
                 "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    row = next(r for r in info["ids"] if r["id"] == "0x149")
    assert row["message"] == "Get_Encoder_Estimates @node 10" and row["frames"] == 4001
    assert row["rate_hz"] == pytest.approx(1000.0) and row["used_by"] == ["joint1 position", "joint1 velocity"]
    assert info["unknown_frames"] == 0 and info["start_s"] == layouts.T0
    assert main(["info", str(LOGS / "canopen_collision.asc"), "--joint-map",
                 str(LOGS / "canopen_joint_map.toml")]) == 0
    text = capsys.readouterr().out
    assert "2026-01-01T00:00:00.000+00:00 .. 2026-01-01T00:00:04.000+00:00" in text  # ASC absolute too
    assert "0x080  std   4001    1000.0 Hz  0    SYNC           sampling trigger" in text
    assert "unknown (ID not in the DBC): 0;" in text


def test_joint_map_may_add_a_second_dbc_but_not_a_clashing_one(tmp_path: Path) -> None:
    clash = tmp_path / "clash.dbc"
    clash.write_text('VERSION ""\nBU_: A\nBO_ 9 MINE: 8 A\n SG_ x : 0|8@1+ (1,0) [0|255] "" A\n')
    from fto_fmi.can.dbc import load_dbc

    with pytest.raises(LogError, match=r"clash.dbc: message\(s\) \['MINE'\] clash with"):
        load_dbc(LOGS / "odrive_cansimple.dbc", [clash])
    assert cantools.database.load_file(str(LOGS / "force_truth.dbc")).messages[0].frame_id == 0x7E0
