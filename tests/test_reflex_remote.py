"""The collision reflex closes over the bus, across processes on loopback: python-can-remote's server on
127.0.0.1, ``fto-fmi sim-arm --reflex retract`` (the contact scenario: joint 1 runs into a soft obstacle) and
``fto-fmi listen --send`` as separate processes, and a recorder in this process reading every frame in
the order the bridge relays them; the same run on the hub-less ``udp_loopback`` bus.

Timing is judged in arm time (cycles of the arm's sample clock, 2 ms each at 500 Hz), not in wall-clock
seconds: the arm notes how many cycles it had sent when it read the alarm and which cycle was the first
computed under the reflex. A loaded machine delays processes, but a stalled arm computes no cycles meanwhile,
so the count does not depend on this machine's speed. In bus order (the recorder's view) the reacting cycle
comes after the alarm frame; how many cycles lie between them there also counts the bridge's backlog (frames
the arm sent that the relay had not yet passed on), a property of this machine's load, so it is not bounded."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pytest

from fto_fmi.live.bridge import Bridge, stop_process
from fto_fmi.live.protocol import decode_alarm, load_dbc
from fto_fmi.live.udp_loopback import unused_channel
from fto_fmi.logs.mcap_io import read_mcap
from fto_fmi.sim.scenarios import contact_scenario

#: The cycle rate. sim-arm stamps each frame with its sample time and the bridge keeps the stamps, so a
#: loaded machine that stalls a process delays frames without bending the time the listener estimates on.
#: 500 Hz: the listener (≈ 0.6 ms of CPU per cycle) mostly keeps up with the arm on a loaded 2-core machine
#: (at 1 kHz it lags by seconds there, its own figure); the assertions hold for a late alarm too.
RATE = 500.0
CYCLES = int(4.0 * RATE) + 1


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())", *args]


class Recorder:
    """Every frame on the bus (arbitration id, data), in relay order, read by a thread of this process."""

    def __init__(self, url: str, interface: str = "remote") -> None:
        self.bus = can.Bus(interface=interface, channel=url)
        self.frames: list[tuple[int, bytes]] = []
        self.counts: dict[int, int] = {}  #: frames read so far, by arbitration id
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(0.1)
            if msg is not None:
                self.frames.append((msg.arbitration_id, bytes(msg.data)))
                self.counts[msg.arbitration_id] = self.counts.get(msg.arbitration_id, 0) + 1

    def wait_for(self, arbitration_id: int, count: int, timeout: float) -> int:
        """Wait until ``count`` frames of ``arbitration_id`` were read (at most ``timeout`` s); how many were."""
        deadline = time.monotonic() + timeout
        while self.counts.get(arbitration_id, 0) < count and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.counts.get(arbitration_id, 0)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.bus.shutdown()


@pytest.fixture(scope="module")
def bridge(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Bridge]:
    """One loopback bridge for the module's tests on ``remote`` (each test's processes are stopped before it
    ends, so none hears another's frames); started once, not per test."""
    with Bridge(channel="arm", log=tmp_path_factory.mktemp("bridge") / "bridge.log") as started:
        yield started


@contextmanager
def _channel(interface: str, bridge: Bridge | None) -> Iterator[str]:
    """The channel of a bus of ``interface`` for one test: the module's bridge's URL or a udp_loopback channel
    of its own."""
    if interface == "remote":
        assert bridge is not None
        yield bridge.url
    else:
        yield unused_channel()


@pytest.mark.timeout(240)
def test_retract_reflex_reacts_within_10_ms_of_the_alarm_and_the_contact_force_falls(tmp_path: Path,
                                                                                      bridge: Bridge) -> None:
    _retract_reflex_run(tmp_path, "remote", bridge)


@pytest.mark.timeout(240)
def test_retract_reflex_over_the_udp_loopback_bus_reacts_within_10_ms_and_the_force_falls(tmp_path: Path) -> None:
    """The same run on the hub-less udp_loopback bus (no bridge process): the same reaction, and no datagram
    the recorder or the listener missed."""
    _retract_reflex_run(tmp_path, "udp_loopback")


def _retract_reflex_run(tmp_path: Path, interface: str, bridge: Bridge | None = None) -> None:
    db = load_dbc()
    alarm_id = db.get_message_by_name("FTO_ALARM").frame_id
    joint1_id = db.get_message_by_name("JOINT1_FEEDBACK").frame_id
    estimate_id = db.get_message_by_name("FTO_ESTIMATE_A").frame_id
    procs: list[subprocess.Popen] = []  # type: ignore[type-arg]
    with _channel(interface, bridge) as url:
        recorder = Recorder(url, interface)
        try:
            listen_out = tmp_path / "listen.out"
            with open(listen_out, "wb") as out:
                # explicit thresholds: the alarm is the contact's, not a noise-calibration transient
                listener = subprocess.Popen(_cli(
                    "listen", "-i", interface, "-c", url, "--rate", str(RATE), "--send", "--quiet",
                    "--contact", "3,3", "--collision", "5,5", "--record", str(tmp_path / "live.mcap"),
                    "--summary", str(tmp_path / "listen.json"), "--duration", "90"),
                    stdout=out, stderr=subprocess.STDOUT)
            procs.append(listener)
            sim = subprocess.run(_cli(
                "sim-arm", "-i", interface, "-c", url, "--scenario", "contact", "--rate", str(RATE),
                "--reflex", "retract", "--summary", str(tmp_path / "sim.json"), "--wait-for-listener", "40"),
                capture_output=True, text=True, timeout=90)
            assert sim.returncode == 0, sim.stdout + sim.stderr
            # the listener estimated every cycle once its estimate frames (one FTO_ESTIMATE_A per cycle, sent
            # after the cycle's last frame was read) are all on the bus: then SIGTERM ends it, as a user does
            estimated = recorder.wait_for(estimate_id, CYCLES, 80)
            assert estimated == CYCLES, f"{estimated} of {CYCLES} cycles estimated: {listen_out.read_text()}"
            assert stop_process(listener, timeout=30) == 0, listen_out.read_text()
        finally:
            for proc in procs:
                stop_process(proc)
            recorder.stop()
    assert getattr(recorder.bus, "rx_overflows", 0) == 0  # (udp_loopback: no datagram dropped for the recorder)
    sent = json.loads((tmp_path / "sim.json").read_text())
    assert sent["mode"] == "realtime" and sent["send_errors"] == 0 and sent["cycles"] == CYCLES
    assert sent["reflexes"] == 1 and len(sent["reflex_events"]) == 1, sent
    event = sent["reflex_events"][0]
    assert event["kind"] == "retract" and event["alarm_state"] == "collision"
    k = event["sample"]  # the first cycle computed under the reflex (loop 1: cycle index = sample)
    # arm time: the alarm was read after cycle k - 1 went out, and cycle k already reacted
    assert event["cycles_sent"] == k and event["reaction_cycles"] == 1
    assert event["reaction_cycles"] / RATE <= 0.010

    # bus order: the alarm frame that started the reflex, and the arm's cycles before it
    cycles_before = 0
    alarm_at: int | None = None
    for arb_id, data in recorder.frames:
        if arb_id == joint1_id:
            cycles_before += 1
        elif arb_id == alarm_id:
            alarm = decode_alarm(db, can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))
            if alarm["counter"] == event["alarm_counter"] and alarm["state"] == "collision":
                alarm_at = cycles_before
                break
    assert alarm_at is not None, "the alarm frame that started the reflex is not on the bus"
    assert sum(1 for a, _ in recorder.frames if a == joint1_id) == CYCLES  # the recorder saw every cycle
    assert alarm_at <= k  # causality on the bus: the reaction follows the alarm frame

    # what the listener recorded (another process's view): the contact came first, then the arm backed off
    samples = read_mcap(tmp_path / "live.mcap")
    assert len(samples) == CYCLES and samples.tau_ext_ref is not None
    force = samples.tau_ext_ref[:, 0]  # τ_d on joint 1: the obstacle's push, N·m (<= 0)
    first_contact = int(np.flatnonzero(force)[0])
    assert first_contact < alarm_at <= k  # the alarm answered the contact
    peak = int(np.argmin(force))
    assert k - 3 <= peak <= k + int(0.030 * RATE), (peak, k)  # the force stopped rising right after the reflex
    assert force[-1] == 0.0  # backed out of the obstacle: the force fell to zero
    assert samples.qd[k - 3, 0] > 0 > samples.qd[k + int(0.1 * RATE), 0]  # into the obstacle, then back off
    # without the reflex the PID keeps pushing: the same run's force never falls and ends beyond this peak
    unreacted = replace(contact_scenario(), dt=1 / RATE).run(seed=0).tau_d[:, 0]
    assert unreacted[-1] < -50.0 and unreacted[-1] < force.min() < 0 and unreacted[-1] <= unreacted[k:].min() + 1


@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode", ["duration", "loop"])
def test_sim_arm_sends_at_once_for_any_duration(tmp_path: Path, bridge: Bridge, mode: str) -> None:
    """An hour-long run (or a loop) starts sending at once: the arm computes each cycle when it is due, so
    the first frames arrive long before an hour of simulation could be made; SIGTERM ends it cleanly with
    its summary."""
    recorder = Recorder(bridge.url)
    args = ["--duration", "3600"] + (["--loop"] if mode == "loop" else [])
    proc = subprocess.Popen(_cli("sim-arm", "-i", "remote", "-c", bridge.url, "--scenario", "paper",
                                 "--summary", str(tmp_path / "sim.json"), *args),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while len(recorder.frames) < 300 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert len(recorder.frames) >= 300, "no frames from sim-arm"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        stop_process(proc)
        recorder.stop()
    assert getattr(recorder.bus, "rx_overflows", 0) == 0  # (udp_loopback: no datagram dropped for the recorder)
    sent = json.loads((tmp_path / "sim.json").read_text())
    assert sent["mode"] == "realtime" and 100 <= sent["cycles"] < 3_600_000 and sent["first_frame_s"] is not None
    assert sent["reflexes"] == 0 and "late_cycles" in sent


def test_cycles_made_on_demand_are_the_frames_of_the_scenario_run() -> None:
    """sim-arm's cycles computed as they are due (C plant stepped, frames encoded per cycle) are, byte for
    byte and stamp for stamp, the frames of ``scenario.run(seed)`` encoded by the protocol module."""
    from fto_fmi.live.arm_cycles import PlantCycles
    from fto_fmi.live.transmitter import scenario_frames
    from fto_fmi.sim import get_scenario

    db = load_dbc()
    sc = get_scenario("collision")
    want = scenario_frames(db, sc, seed=3)
    cycles = PlantCycles(db, sc, 3)
    for loop in range(2):  # a second pass (--loop) starts the scenario over and repeats it exactly
        for i in range(len(cycles)):
            got = cycles[i]
            assert [(f.arbitration_id, bytes(f.data), f.timestamp, f.dlc) for f in got] == \
                [(f.arbitration_id, bytes(f.data), f.timestamp, f.dlc) for f in want[i]], (loop, i)
    assert cycles.loops == 2
    with pytest.raises(Exception, match="out of order"):
        cycles[7]
