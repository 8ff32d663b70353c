"""Cycle assembly faults and the in-process live listener (python-can ``virtual`` interface)."""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from dataclasses import replace

import can
import numpy as np
import pytest

from fto_fmi.can.joint_map import JointMap, Sampling
from fto_fmi.cli import main
from fto_fmi.live.assembler import CycleAssembler
from fto_fmi.live.listener import LatencyStats, LiveEstimator, run
from fto_fmi.live.protocol import decode_alarm, feedback_frames, load_dbc, truth_frames
from fto_fmi.live.transmitter import Transmitter, encode_run, scenario_frames
from fto_fmi.logs.canlog import read_can_log, write_can_log
from fto_fmi.pipeline import StreamingEstimator, build_observers, estimate
from fto_fmi.sim import get_scenario

PERIOD = 1e-3


@pytest.fixture(scope="module")
def db():  # noqa: ANN201
    return load_dbc()


def _cycles(db, n_cycles: int, t0: float = 100.0, truth: bool = True):  # noqa: ANN001, ANN202
    """Frames of a smooth 2-joint motion, cycle by cycle (truth first), µs-exact timestamps."""
    k = np.arange(n_cycles)
    t = t0 + k * PERIOD
    q = np.stack([0.1 + 0.2 * k * PERIOD, 0.5 - 0.1 * k * PERIOD], axis=1)
    qd = np.tile([0.2, -0.1], (n_cycles, 1))
    tau = np.stack([np.sin(k / 50), np.cos(k / 50)], axis=1)
    tau_d = np.tile([0.0, 1.0], (n_cycles, 1)) if truth else None
    return encode_run(db, t, q, qd, tau, tau_d)


def _feed(asm: CycleAssembler, frames):  # noqa: ANN001, ANN202
    out = []
    for f in frames:
        out += asm.feed(f)
    return out + asm.flush()


def test_clean_stream_gives_one_cycle_per_period(db) -> None:  # noqa: ANN001
    asm = CycleAssembler(JointMap.default(), db)
    cycles = _feed(asm, [f for c in _cycles(db, 50) for f in c])
    assert len(cycles) == 50 and asm.counters.dropped_cycles == 0
    assert [c.reset for c in cycles] == [True] + [False] * 49
    assert np.allclose(np.diff([c.t for c in cycles]), PERIOD)
    assert all(c.tau_ext_ref is not None and c.tau_ext_ref[1] == pytest.approx(1.0) for c in cycles)


def test_reordering_and_bursts_within_a_cycle_change_nothing(db) -> None:  # noqa: ANN001
    cycles = _cycles(db, 40)
    timed = replace(JointMap.default(), sampling=Sampling())  # by time: frames may come in any order
    ref = _feed(CycleAssembler(timed, db), [f for c in cycles for f in c])
    rng = np.random.default_rng(3)
    shuffled = []
    for c in cycles:
        order = rng.permutation(len(c))
        stamps = sorted(f.timestamp for f in c)
        for i, f in zip(order, stamps, strict=True):
            g = c[i]
            shuffled.append(can.Message(timestamp=f, arbitration_id=g.arbitration_id, data=g.data,
                                        is_extended_id=False))
    got = _feed(CycleAssembler(timed, db), shuffled)
    assert len(got) == len(ref) == 40
    for a, b in zip(ref, got, strict=True):
        assert a.t == b.t and np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)


def test_unknown_ids_bad_dlc_error_frames_are_counted(db) -> None:  # noqa: ANN001
    frames = [f for c in _cycles(db, 10) for f in c]
    noise = [can.Message(timestamp=100.0002, arbitration_id=0x555, data=bytes(8), is_extended_id=False),
             can.Message(timestamp=100.0003, arbitration_id=0x101, data=bytes(5), is_extended_id=False),
             can.Message(timestamp=100.0004, is_error_frame=True),
             can.Message(timestamp=100.0005, arbitration_id=0x101, is_remote_frame=True, is_extended_id=False)]
    asm = CycleAssembler(JointMap.default(), db)
    cycles = _feed(asm, frames[:3] + noise + frames[3:])
    c = asm.counters
    assert (c.unknown_ids, c.bad_dlc, c.error_frames, c.remote_frames) == (1, 1, 1, 1)
    assert len(cycles) == 10 and c.dropped_cycles == 0


def test_missing_joint_drops_the_cycle_and_counts_it(db) -> None:  # noqa: ANN001
    cycles = _cycles(db, 30)
    frames = [f for k, c in enumerate(cycles) for f in c if not (k in (10, 11, 20) and f.arbitration_id == 0x102)]
    asm = CycleAssembler(JointMap.default(), db)
    got = _feed(asm, frames)
    assert len(got) == 27
    assert asm.counters.dropped_cycles == 3 and asm.counters.missing == {"joint1": 0, "joint2": 3}


def test_missing_truth_keeps_the_cycle_without_reference(db) -> None:  # noqa: ANN001
    cycles = _cycles(db, 12)
    frames = [f for k, c in enumerate(cycles) for f in c if not (k == 5 and f.arbitration_id == 0x181)]
    asm = CycleAssembler(JointMap.default(), db)
    got = _feed(asm, frames)
    assert len(got) == 12 and asm.counters.truth_missing == 1
    assert got[5].tau_ext_ref is None and got[6].tau_ext_ref is not None


def test_a_stamp_slightly_behind_is_not_a_time_jump(db) -> None:  # noqa: ANN001
    frames = [f for c in _cycles(db, 20) for f in c]
    frames[31].timestamp = frames[30].timestamp - 5e-5  # merged channels: 50 µs out of order
    asm = CycleAssembler(JointMap.default(), db)
    got = _feed(asm, frames)
    assert len(got) == 20 and asm.counters.time_jumps == 0 and [c.index for c in got if c.reset] == [0]


@pytest.mark.parametrize("fault,reason", [("time_jump", "time_jump"), ("gap", "gap"), ("restart", "restart")])
def test_time_jumps_gaps_and_restarts_flag_a_reset(db, fault: str, reason: str) -> None:  # noqa: ANN001
    first = _cycles(db, 20)
    if fault == "time_jump":
        second = _cycles(db, 20, t0=50.0)
    elif fault == "gap":
        second = _cycles(db, 20, t0=100.0 + 20 * PERIOD + 0.5)
    else:  # the arm restarted: time goes on, positions jump back to a start pose
        k = np.arange(20)
        second = encode_run(db, 100.0 + (20 + k) * PERIOD, np.tile([1.0, -1.0], (20, 1)),
                            np.zeros((20, 2)), np.zeros((20, 2)), np.zeros((20, 2)))
    asm = CycleAssembler(JointMap.default(), db)
    got = _feed(asm, [f for c in first + second for f in c])
    assert len(got) == 40
    assert [c.index for c in got if c.reset] == [0, 20]
    assert got[20].reason == reason and getattr(asm.counters, reason + "s") == 1


def test_a_stalled_sender_is_not_an_arm_restart(db) -> None:  # noqa: ANN001
    """A fast joint (3 rad/s) whose sender stalls 60 ms mid-run, then sends its backlog in a burst: no tick
    was lost, so the grid clock keeps every sample on the period (it does not re-anchor on the burst), the
    position is where the velocity puts it one period on and no restart is declared (a stall of the
    sending machine, CI's false 'restart')."""
    k = np.arange(60)
    q = np.stack([3.0 * k * PERIOD, -3.0 * k * PERIOD], axis=1)
    qd = np.tile([3.0, -3.0], (60, 1))
    cycles = encode_run(db, 100.0 + k * PERIOD, q, qd, np.zeros((60, 2)), None)
    stall_end = 100.0 + 30 * PERIOD + 0.06
    frames = []
    for i, c in enumerate(cycles):
        for f in c:
            if i >= 30:  # the backlog: every later frame is late by 60 ms and comes back to back
                f = can.Message(timestamp=max(f.timestamp, stall_end + (i - 30) * 1e-5),
                                arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)
            frames.append(f)
    asm = CycleAssembler(JointMap.default(), db, period=PERIOD)
    got = _feed(asm, frames)
    assert len(got) == 60 and asm.counters.clock_resyncs == 0
    assert np.round(np.diff([c.t for c in got]) / PERIOD, 6).tolist() == [1.0] * 59
    assert asm.counters.restarts == 0 and [c.index for c in got if c.reset] == [0]


def _listener(db, scenario, period=None, **kw):  # noqa: ANN001, ANN202
    obs = build_observers({"FTO": scenario.observers["FTO"], "GMO": scenario.observers["GMO"]}, 2)
    est = StreamingEstimator(scenario.robot(), obs, backend="core")
    return LiveEstimator(CycleAssembler(JointMap.default(), db, period=period), est, **kw)


def test_grid_clock_removes_jitter_counts_drops_and_resyncs(db) -> None:  # noqa: ANN001
    rng = np.random.default_rng(7)
    cycles = _cycles(db, 300)
    frames = []
    last = 0.0
    for k, c in enumerate(cycles):
        for f in c:
            if k == 150 and f.arbitration_id == 0x101:
                continue  # one dropped cycle
            stall = 0.006 if k == 100 else 0.0  # the sender stalls 6 ms, then bursts to catch up
            last = max(last + 1e-5, round(f.timestamp + stall + rng.uniform(0, 2e-4), 6))
            frames.append(can.Message(timestamp=last, arbitration_id=f.arbitration_id, data=f.data,
                                      is_extended_id=False))
    shift = [can.Message(timestamp=f.timestamp + 0.05, arbitration_id=f.arbitration_id, data=f.data,
                         is_extended_id=False) for c in _cycles(db, 20, t0=100.3) for f in c]
    asm = CycleAssembler(JointMap.default(), db, period=PERIOD)
    got = _feed(asm, frames + shift)
    t = np.array([c.t for c in got])
    steps = np.round(np.diff(t) / PERIOD, 6)
    assert asm.counters.dropped_cycles == 1 and asm.counters.clock_resyncs == 1
    big = steps[steps > 2]
    assert sorted(set(steps[steps <= 2].tolist())) == [1.0, 2.0] and (steps == 2).sum() == 1
    assert big.size == 1 and 49 < big[0] < 52  # re-anchored on the frame time after the 50 ms jump
    free = _feed(CycleAssembler(JointMap.default(), db), frames)
    assert np.ptp(np.diff([c.t for c in free])) > 5e-4  # the frame clock does jitter


@pytest.fixture
def frequent_thread_switches() -> Iterator[None]:
    """The sender and the listener share the GIL: switch often during the test, restore after it."""
    before = sys.getswitchinterval()
    try:
        yield
    finally:
        sys.setswitchinterval(before)


@pytest.mark.parametrize("period", [None, PERIOD])
@pytest.mark.usefixtures("frequent_thread_switches")
def test_listener_equals_batch_estimate_of_its_candump_log(db, tmp_path, period) -> None:  # noqa: ANN001
    """Frames over the virtual bus → live estimates; the same frames as a candump log → read_can_log →
    pipeline.estimate: bit-identical times and estimates (same cycles, same core), with frame times and
    with the grid clock."""
    sys.setswitchinterval(2e-4)
    scenario = replace(get_scenario("collision"), duration=1.5)
    cycles = scenario_frames(db, scenario)
    live: list[tuple[float, dict[str, np.ndarray]]] = []
    li = _listener(db, scenario, period=period,
                   on_estimate=lambda t, e: live.append((t, {k: v.copy() for k, v in e.items()})))
    received: list[can.Message] = []
    channel = f"bitid-{id(li)}"
    rx = can.Bus(interface="virtual", channel=channel)
    tx = can.Bus(interface="virtual", channel=channel)
    notifier = can.Notifier(rx, [li, received.append], timeout=0.05)
    try:
        Transmitter(tx, cycles, scenario.dt).run()
        for _ in range(3000):  # ≤ 60 s: a loaded machine lags; the test judges what arrives
            if len(received) == sum(len(c) for c in cycles):
                break
            threading.Event().wait(0.02)
    finally:
        notifier.stop()
        rx.shutdown()
        tx.shutdown()
    li.finish()
    assert len(received) == sum(len(c) for c in cycles)
    log = tmp_path / "run.log"
    write_can_log(received, log)
    samples = read_can_log(log, joint_map=JointMap.default(),
                           assembler=None if period is None else {"period": period})
    if period is None:  # what `fto-fmi analyze run.log` computes: its reader, robot, estimates, detection
        from fto_fmi.analysis import AnalyzeOptions, read_samples, run_analysis

        options = AnalyzeOptions(observers=("FTO", "GMO"), backend="core",
                                 params={k: dict(scenario.observers[k]) for k in ("FTO", "GMO")})
        analysis = run_analysis(read_samples(log, options), options)
        batch = analysis.estimates
        batch_events = [(e.joint, e.level, e.onset, e.peak, e.end) for e in analysis.detections["FTO"].events]
        live_events = [(e.joint, e.level, e.onset, e.peak, e.end) for e in li.detector.events()]
        assert batch_events and live_events == batch_events  # the streaming detector finds the same events
    else:
        batch = estimate(samples, scenario.robot(), li.estimator.observers, backend="core")
    assert len(live) == len(samples) == li.assembler.counters.cycles == len(batch.samples)
    assert np.array_equal(np.array([t for t, _ in live]), batch.samples.t)
    for name in ("FTO", "GMO"):
        assert np.array_equal(np.array([e[name] for _, e in live]), batch.tau_ext[name])


def test_joint_that_stops_reporting_raises_a_timeout_alarm_frame(db) -> None:  # noqa: ANN001
    scenario = get_scenario("collision")
    channel = "stale-test"
    alarms: list[can.Message] = []
    li = _listener(db, scenario, joint_timeout=0.02, send=True)
    bus = can.Bus(interface="virtual", channel=channel)
    watcher = can.Bus(interface="virtual", channel=channel)
    li.bus = bus
    cycles = _cycles(db, 200)
    for k, c in enumerate(cycles):
        for f in c:
            if k >= 100 and f.arbitration_id == 0x102:
                continue  # joint 2 goes silent after 0.1 s
            li.on_message_received(f)
    while (m := watcher.recv(0.05)) is not None:
        if m.arbitration_id == 0x080:
            alarms.append(m)
    bus.shutdown()
    watcher.shutdown()
    assert li.counters.joint_timeouts == 1
    assert li.assembler.counters.dropped_cycles >= 99 and li.counters.estimates == 100
    assert li.assembler.counters.missing == {"joint1": 0, "joint2": li.assembler.counters.dropped_cycles}
    notes = [e for e in li.events if e["kind"] == "joint_timeout"]
    assert len(notes) == 1 and notes[0]["joints"] == ["joint2"]
    states = [decode_alarm(db, m) for m in alarms]
    assert states[-1]["state"] == "joint_timeout" and states[-1]["stale_joints"] == [1]


class _FlakyBus(can.BusABC):
    """A virtual bus that fails once after ``fail_after`` received frames (the cable was pulled)."""

    def __init__(self, channel: str, fail_after: int | None) -> None:
        self._inner = can.Bus(interface="virtual", channel=channel)
        self._left = fail_after
        super().__init__(channel)

    def _recv_internal(self, timeout):  # noqa: ANN001, ANN202
        if self._left is not None:
            if self._left <= 0:
                raise can.CanOperationError("interface went down")
            self._left -= 1
        return self._inner.recv(timeout), False

    def send(self, msg, timeout=None) -> None:  # noqa: ANN001
        self._inner.send(msg, timeout)

    def shutdown(self) -> None:
        self._inner.shutdown()
        super().shutdown()


def test_bus_that_goes_away_is_reopened_with_backoff(db) -> None:  # noqa: ANN001
    scenario = get_scenario("collision")
    li = _listener(db, scenario)
    opens: list[int] = []
    channel = "flaky-test"

    def open_bus() -> can.BusABC:
        opens.append(1)
        if len(opens) == 2:
            raise can.CanInitializationError("still down")
        return _FlakyBus(channel, 150 if len(opens) == 1 else None)

    stop = threading.Event()
    worker = threading.Thread(target=run, args=(open_bus, li), kwargs={"stop": stop, "backoff": (0.01, 0.05),
                                                                      "duration": 60.0})
    tx = can.Bus(interface="virtual", channel=channel)
    worker.start()
    try:
        threading.Event().wait(0.1)
        for k, c in enumerate(_cycles(db, 400)):
            for f in c:
                tx.send(f)
            threading.Event().wait(0.002 if k % 10 == 0 else 0)
            if k == 100:
                for _ in range(1500):  # ≤ 30 s: wait for the failure and the reconnect before sending on
                    if li.counters.reconnects:
                        break
                    threading.Event().wait(0.02)
        for _ in range(1500):  # ≤ 30 s for the listener to work off what was sent
            if li.counters.estimates > 300:
                break
            threading.Event().wait(0.02)
    finally:
        stop.set()
        worker.join(5)
        tx.shutdown()
    assert not worker.is_alive()
    assert li.counters.bus_errors == 2 and li.counters.reconnects == 1 and len(opens) == 3
    assert li.counters.estimates > 300, li.assembler.counters


def test_latency_histogram_quantiles() -> None:
    lat = LatencyStats(limit=0.01)
    for us in range(1, 101):
        lat.add(us * 1e-6)
    lat.add(0.5)
    d = lat.describe()
    assert d["count"] == 101 and d["over_limit"] == 1 and d["max_ms"] == pytest.approx(500.0)
    assert lat.quantile(0.5) == pytest.approx(51e-6) and lat.quantile(0.005) == pytest.approx(1e-6, abs=1e-9)


def test_vcan_without_kernel_support_says_so_in_one_line(monkeypatch, capsys) -> None:  # noqa: ANN001
    from fto_fmi.cli import vcan

    monkeypatch.setattr(vcan, "kernel_has_can", lambda: False)
    assert main(["vcan", "up"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no SocketCAN support" in err and "can_remote" in err and "-i remote" in err
    assert main(["vcan", "up", "--dry-run", "--channel", "vcan3"]) == 0
    assert capsys.readouterr().out.splitlines() == ["ip link add dev vcan3 type vcan", "ip link set up vcan3"]


def test_truth_frames_of_a_seven_joint_arm_assemble(db) -> None:  # noqa: ANN001
    names = [f"panda_joint{k}" for k in range(1, 8)]
    asm = CycleAssembler(JointMap.mit_arm(names), db)
    tau_d = np.linspace(-5, 5, 7)
    frames = truth_frames(db, 1.0, tau_d) + feedback_frames(db, 1.0, np.zeros(7), np.zeros(7), np.ones(7))
    (cycle,) = _feed(asm, frames)
    assert np.allclose(cycle.tau_ext_ref, tau_d, atol=0.0025) and np.allclose(cycle.tau, 1.0, atol=0.03)


def test_send_puts_the_estimate_on_the_bus(db) -> None:  # noqa: ANN001
    scenario = get_scenario("collision")
    channel = "send-test"
    li = _listener(db, scenario, send=True)
    li.bus = can.Bus(interface="virtual", channel=channel)
    watcher = can.Bus(interface="virtual", channel=channel)
    est: list[np.ndarray] = []
    li.on_estimate = lambda t, e: est.append(e["FTO"].copy())
    try:
        for c in _cycles(db, 30):
            for f in c:
                li.on_message_received(f)
        sent = []
        while (m := watcher.recv(0.05)) is not None:
            if m.arbitration_id == 0x201:
                sent.append(db.decode_message(m.arbitration_id, m.data))
    finally:
        li.bus.shutdown()
        watcher.shutdown()
    assert len(sent) == len(est) == 30
    got = np.array([[d["tau_ext_1"], d["tau_ext_2"]] for d in sent])
    assert np.max(np.abs(got - np.clip(np.array(est), -163.84, 163.835))) <= 0.0025 + 1e-12


def test_seven_joint_panda_through_the_protocol_detects_its_collision(db) -> None:  # noqa: ANN001
    from fto_fmi.live.transmitter import scenario_for
    from fto_fmi.robots.select import robot_from_args

    pytest.importorskip("pinocchio")
    scenario = scenario_for("panda_collision", duration=1.5)  # link5 hit at 1.2 s
    cycles = scenario_frames(db, scenario)
    robot = robot_from_args("panda")
    est = StreamingEstimator(robot, build_observers(["FTO"], 7), backend="core")
    li = LiveEstimator(CycleAssembler(JointMap.mit_arm(robot.joint_names), db, period=PERIOD), est)
    for k, c in enumerate(cycles):
        for i, f in enumerate(c):
            li.on_message_received(can.Message(timestamp=1000 + k * PERIOD + i * 1e-5,
                                               arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False))
    li.finish()
    assert li.assembler.counters.cycles == len(cycles) and len(cycles[0]) == 9  # 2 truth + 7 feedback
    score = li.detection_score()
    assert score is not None
    hit = [(j, v["collision"]) for j, v in score.items() if v["collision"]["episodes"]]
    assert hit and all(s["missed"] == 0 and s["max_delay"] <= 0.02 for _, s in hit)


def test_sim_arm_waits_for_a_listener_and_says_when_none_came(db, capsys) -> None:  # noqa: ANN001
    from fto_fmi.live.transmitter import wait_for_frame

    bus = can.Bus(interface="virtual", channel="announce-test")
    other = can.Bus(interface="virtual", channel="announce-test")
    try:
        assert not wait_for_frame(bus, 0x080, 0.1)
        li = _listener(db, get_scenario("collision"), send=True)
        li.bus = other
        li.announce()
        assert wait_for_frame(bus, 0x080, 1.0)
    finally:
        bus.shutdown()
        other.shutdown()
    rc = main(["sim-arm", "-i", "virtual", "-c", "nobody-here", "--duration", "0.05", "--wait-for-listener", "0.2"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and "no listener announced itself within 0.2 s" in err


def test_sim_arm_sends_every_cycle_of_a_short_scenario(db, monkeypatch) -> None:  # noqa: ANN001
    """The bus comes from python-can's environment when -i/-c are not given, as python-can's tools do."""
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "short-run")
    rx = can.Bus(interface="virtual", channel="short-run")
    try:
        assert main(["sim-arm", "--duration", "0.2", "--rate", "500"]) == 0
        frames = []
        while (m := rx.recv(0.05)) is not None:
            frames.append(m)
    finally:
        rx.shutdown()
    assert len(frames) == 101 * 3  # 0.2 s at 500 Hz: cycles 0 … 100, truth + 2 feedback each
    asm = CycleAssembler(JointMap.default(), db)
    cycles = _feed(asm, frames)
    assert len(cycles) == 101 and asm.counters.dropped_cycles == 0


def test_record_writes_the_overlay_topics_and_reads_back(db, tmp_path) -> None:  # noqa: ANN001
    import json as _json

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from fto_fmi.live.recorder import McapRecorder
    from fto_fmi.logs.mcap_io import read_mcap

    scenario = replace(get_scenario("collision"), duration=1.5)  # joint2 hit at 1.2 s
    cycles = scenario_frames(db, scenario)
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, ("joint1", "joint2"), ["FTO", "GMO"])
    live: list[np.ndarray] = []
    li = _listener(db, scenario, recorder=rec, on_estimate=lambda t, e: live.append(e["FTO"].copy()))
    for k, c in enumerate(cycles):
        for f in c:
            li.on_message_received(can.Message(timestamp=1000.0 + k * scenario.dt, arbitration_id=f.arbitration_id,
                                               data=f.data, is_extended_id=False))
    li.finish()
    assert not path.exists()  # nothing under the final name before close
    rec.close()
    samples = read_mcap(path)
    assert len(samples) == len(cycles) == len(live) and samples.tau_ext_ref is not None
    assert samples.meta["t0_ns"] == 1000 * 10**9
    est, events = [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message in reader.iter_messages(topics=["/fto/events"]):
            if channel.topic == "/fto/events":
                events.append(_json.loads(message.data))
        fh.seek(0)
        for _, _, _, ros in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/fto/FTO/tau_ext"]):
            est.append(list(ros.effort))
    assert np.array_equal(np.array(est), np.array(live))
    assert any(e["joint"] == "joint2" and e["level"] == "collision" and 1.2 <= e["onset"] <= 1.22 for e in events)


def _record(path, hand_over: int, n: int = 237, events: bool = True, **kwargs):  # noqa: ANN001, ANN202
    """``n`` cycles and (``events``) a few events, every 61st cycle, so they fall inside hand-over batches,
    through a :class:`McapRecorder` handing ``hand_over`` cycles at once to its writer; the recorder."""
    from fto_fmi.live.recorder import McapRecorder

    rec = McapRecorder(path, ("joint1", "joint2"), ["FTO"], hand_over=hand_over, **kwargs)
    rng = np.random.default_rng(5)
    for k in range(n):
        q, qd, tau, ref, est = rng.normal(size=(5, 2))
        rec.write_cycle(k * 1e-3, q, qd, tau, ref if k % 3 else None, {"FTO": est})
        if events and k % 61 == 60:
            rec.write_event(k * 1e-3, {"kind": "observer_reset", "reason": "gap"})
    return rec


def test_recorder_handing_cycles_over_in_batches_writes_the_same_file(tmp_path) -> None:  # noqa: ANN001
    """Cycles handed to the writer thread 50 at a time (the default) or one by one (the way before): the same
    MCAP, byte for byte, events in call order among the cycles; nothing dropped."""
    files = []
    for hand_over in (1, 50):
        rec = _record(tmp_path / f"h{hand_over}.mcap", hand_over)
        rec.close()
        assert (rec.written, rec.dropped) == (237, 0)
        files.append((tmp_path / f"h{hand_over}.mcap").read_bytes())
    assert files[0] == files[1]
    with pytest.raises(ValueError, match="hand_over must be >= 1"):
        _record(tmp_path / "bad.mcap", 0)


def test_recorder_with_a_full_queue_counts_every_cycle_it_dropped(tmp_path, monkeypatch) -> None:  # noqa: ANN001
    """A writer that cannot keep up (stalled here): batches that find the queue full are dropped and every
    cycle of them counted; written + dropped = cycles given."""
    import threading

    from fto_fmi.live import recorder as recorder_module

    gate = threading.Event()
    real_flush = recorder_module.McapRecorder._flush

    def stalled(self, cycles):  # noqa: ANN001, ANN202
        gate.wait(30)
        return real_flush(self, cycles)

    monkeypatch.setattr(recorder_module.McapRecorder, "_flush", stalled)
    rec = _record(tmp_path / "full.mcap", 50, n=400, events=False, max_queue=100)  # room for 2 batches
    gate.set()
    rec.close()
    assert rec.dropped >= 150 and rec.dropped % 50 == 0  # the writer holds one batch, the queue two: 5 of 8 lost
    assert rec.written + rec.dropped == 400


def test_robot_may_model_a_subset_of_the_mapped_joints_in_its_own_order(db) -> None:  # noqa: ANN001
    from fto_fmi.errors import SampleError
    from fto_fmi.robots import Planar2Link

    jm = JointMap.mit_arm([f"j{k}" for k in range(1, 8)], truth=False)
    robot = Planar2Link(joint_names=("j3", "j1"))
    seen: list[np.ndarray] = []
    li = LiveEstimator(CycleAssembler(jm, db), StreamingEstimator(robot, build_observers(["GMO"], 2)),
                       on_estimate=lambda t, e: seen.append(e["GMO"]))
    q = np.arange(7) * 0.1
    for k in range(5):
        for f in feedback_frames(db, 1 + k * PERIOD, q, np.zeros(7), np.arange(7) + 1.0):
            li.on_message_received(f)
    assert li.counters.estimates == 5
    ref = StreamingEstimator(robot, build_observers(["GMO"], 2))
    decoded = [db.decode_message(0x101 + j, feedback_frames(db, 0.0, q, np.zeros(7), np.arange(7) + 1.0)[j].data)
               for j in (2, 0)]
    qq = np.array([d["position"] for d in decoded])
    tt = np.array([d["torque"] for d in decoded])
    expect = [ref.step(k * PERIOD, qq, np.array([d["velocity"] for d in decoded]), tt)["GMO"] for k in range(5)]
    assert np.array_equal(np.array(seen), np.array(expect))
    with pytest.raises(SampleError, match="not all in the joint map"):
        LiveEstimator(CycleAssembler(jm, db), StreamingEstimator(Planar2Link(joint_names=("j1", "x")),
                                                                 build_observers(["GMO"], 2)))


def test_a_failing_cycle_is_counted_and_the_listener_goes_on(db, monkeypatch) -> None:  # noqa: ANN001
    li = _listener(db, get_scenario("collision"))
    real = li.estimator.step
    calls = {"n": 0}

    def flaky(*args):  # noqa: ANN002, ANN202
        calls["n"] += 1
        if calls["n"] == 3:
            raise FloatingPointError("boom")
        return real(*args)

    monkeypatch.setattr(li.estimator, "step", flaky)
    for c in _cycles(db, 10):
        for f in c:
            li.on_message_received(f)
    assert li.counters.processing_errors == 1 and li.counters.estimates == 9
    assert li.last_error == "FloatingPointError: boom" and li.counters.bus_errors == 0


@pytest.mark.parametrize("wait", ["select", "recv"])
def test_transmitter_idle_wait_reads_every_frame_others_sent_in_order(wait: str) -> None:
    """Both idle waits of the arm hand on_receive every frame that passes its filter, in order: frames of one
    datagram held in the bus's own buffer after the first is read (the descriptor no longer shows them) and
    single frames, with the filtered-out ones (estimates) skipped; the select wait selects on the descriptor."""
    from fto_fmi.live.udp_loopback import UdpLoopbackBus, unused_channel

    channel = unused_channel()
    arm = UdpLoopbackBus(channel, preserve_timestamps=True)
    peer = UdpLoopbackBus(channel)
    try:
        arm.set_filters([{"can_id": 0x100, "can_mask": 0x7FF, "extended": False}])
        burst = [can.Message(arbitration_id=i, data=[k], is_extended_id=False)
                 for k, i in enumerate((0x100, 0x7F0, 0x100, 0x100))]
        peer.send_many(burst)  # one datagram: three wanted frames and an estimate between them
        for k in range(3):
            peer.send(can.Message(arbitration_id=0x7F0 if k == 1 else 0x100, data=[10 + k], is_extended_id=False))
        got: list[bytes] = []
        cycles = [[can.Message(arbitration_id=0x200, data=[j], is_extended_id=False)] for j in range(40)]
        tx = Transmitter(arm, cycles, 2e-3, on_receive=lambda m: got.append(bytes(m.data)), wait=wait)
        assert (tx._fd is not None) == (wait == "select")
        stats = tx.run()
        assert stats.cycles == 40 and stats.frames == 40
        assert got == [bytes([0]), bytes([2]), bytes([3]), bytes([10]), bytes([12])]
        assert stats.received == 5
    finally:
        arm.shutdown()
        peer.shutdown()


def test_transmitter_rejects_an_unknown_idle_wait(db) -> None:  # noqa: ANN001
    bus = can.Bus(interface="virtual", channel="w")
    try:
        with pytest.raises(Exception, match="wait must be one of"):
            Transmitter(bus, [[]], 1e-3, wait="spin")
    finally:
        bus.shutdown()


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8])
def test_fast_estimate_and_truth_frames_equal_the_cantools_ones(db, n: int) -> None:  # noqa: ANN001
    """The grouped encoder the listener sends its estimates with (and the arm its truth) gives the frames of
    protocol.estimate_frames / truth_frames field for field and byte for byte: random values, values beyond
    the signals' ranges (saturated), zeros, tiny and negative values; a non-finite value is refused by both."""
    from fto_fmi.live.fast_frames import GroupedEncoder
    from fto_fmi.live.protocol import ESTIMATE_MESSAGES, estimate_frames

    rng = np.random.default_rng(n)
    rows = [rng.normal(0.0, 30.0, n), rng.uniform(-1e6, 1e6, n), np.zeros(n), np.full(n, -1e-9),
            np.linspace(-500.0, 500.0, n), *rng.normal(0.0, 2.0, (20, n))]
    cases = [(GroupedEncoder(db, ESTIMATE_MESSAGES, "tau_ext", n), estimate_frames),
             (GroupedEncoder(db, ("ARM_TRUTH_A", "ARM_TRUTH_B"), "tau_d", n), truth_frames)]
    fields = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel",
              "dlc", "data", "is_fd", "is_rx", "bitrate_switch", "error_state_indicator")
    for encoder, oracle in cases:
        for k, row in enumerate(rows):
            fast, slow = encoder.frames(12.5 + k * 1e-3, row), oracle(db, 12.5 + k * 1e-3, row)
            assert len(fast) == len(slow) == (n + 3) // 4
            for a, b in zip(fast, slow, strict=True):
                assert {f: getattr(a, f) for f in fields} == {f: getattr(b, f) for f in fields}
                assert type(a.data) is type(b.data) is bytearray
        bad = np.zeros(n)
        bad[-1] = np.nan
        with pytest.raises(Exception, match="not finite"):
            encoder.frames(0.0, bad)
        with pytest.raises(Exception, match="not finite"):
            oracle(db, 0.0, bad)
