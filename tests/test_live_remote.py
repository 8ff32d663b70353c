"""Across processes on loopback: python-can-remote's server on 127.0.0.1, ``fto-fmi sim-arm`` and
``fto-fmi listen`` as separate processes, 10 s at 1 kHz with the 2-DOF arm (collision scenario, looped); the
same run on the hub-less ``udp_loopback`` bus (:mod:`fto_fmi.live.udp_loopback`).

The test asserts what crosses the processes (every frame, every cycle, every collision, in order), not how
fast: the listener stops by itself once it has read every frame (``--stop-when-idle``), so a listener slower
than the arm on a loaded machine lags and is still judged in full. Throughput and latency are figures of
``tools/bench_live.py``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from fto_fmi.cli import main
from fto_fmi.live.bridge import Bridge, stop_process
from fto_fmi.live.udp_loopback import unused_channel
from fto_fmi.logs.mcap_io import read_mcap

SECONDS = 10.0
RATE = 1000.0


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())", *args]


def _wait_for_text(path: Path, text: str, proc: subprocess.Popen, timeout: float) -> None:  # type: ignore[type-arg]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            pytest.fail(f"process exited early ({proc.returncode}): {path.read_text(errors='replace')}")
        time.sleep(0.05)
    pytest.fail(f"{text!r} not printed within {timeout} s")


@pytest.mark.timeout(240)
def test_sim_arm_and_listener_in_separate_processes(tmp_path: Path) -> None:
    """One run, judged on counts and order: the arm's joint map closes each tick on its last feedback frame,
    so a stall of the machine delays cycles but cannot regroup them (no retry needed)."""
    _run_sim_arm_and_listener(tmp_path / "run")


@pytest.mark.timeout(240)
def test_sim_arm_and_listener_in_separate_processes_on_the_udp_loopback_bus(tmp_path: Path) -> None:
    """The same run on the hub-less udp_loopback bus (no bridge process between them)."""
    _run_sim_arm_and_listener(tmp_path / "run", "udp_loopback")


@contextmanager
def _channel(interface: str, tmp_path: Path) -> Iterator[str]:
    """The channel of a bus of ``interface``: the bridge's URL (started and stopped around it) or a udp_loopback
    channel of its own."""
    if interface == "remote":
        with Bridge(channel="arm", log=tmp_path / "bridge.log") as bridge:
            yield bridge.url
    else:
        yield unused_channel()


def _run_sim_arm_and_listener(tmp_path: Path, interface: str = "remote") -> None:
    tmp_path.mkdir()
    procs: list[subprocess.Popen] = []  # type: ignore[type-arg]
    with _channel(interface, tmp_path) as url:
        try:
            listen_out = tmp_path / "listen.out"
            with open(listen_out, "wb") as out:
                listener = subprocess.Popen(_cli(
                    "listen", "-i", interface, "-c", url, "--rate", str(RATE), "--send", "--quiet",
                    "--record", str(tmp_path / "live.mcap"), "--summary", str(tmp_path / "listen.json"),
                    "--duration", "90", "--stop-when-idle", "2"), stdout=out, stderr=subprocess.STDOUT)
            procs.append(listener)
            # started together: sim-arm simulates while the listener starts, and sends once it announced itself
            sim = subprocess.run(_cli(
                "sim-arm", "-i", interface, "-c", url, "--scenario", "collision", "--loop",
                "--duration", str(SECONDS), "--rate", str(RATE), "--summary", str(tmp_path / "sim.json"),
                "--wait-for-listener", "40"), capture_output=True, text=True, timeout=90)
            assert sim.returncode == 0, sim.stdout + sim.stderr
            # the listener ends by itself once it has read every frame and the bus stayed quiet for 2 s: a
            # listener slower than the arm lags, and still estimates every cycle
            assert listener.wait(timeout=80) == 0, listen_out.read_text()
        finally:
            for proc in procs:
                stop_process(proc)
    sent = json.loads((tmp_path / "sim.json").read_text())
    got = json.loads((tmp_path / "listen.json").read_text())
    a, li = got["assembler"], got["listener"]
    assert sent["frames"] == int(SECONDS * RATE) * 3 and sent["send_errors"] == 0
    assert a["frames"] == sent["frames"], "frames lost between the processes"
    assert li["rx_overflows"] == 0
    assert a["dropped_cycles"] == 0 and a["cycles"] == sent["cycles"] and a["unknown_ids"] == 0
    assert a["restarts"] == 2  # the scenario looped twice: the arm 'restarted'
    # a stall of the sending process longer than the gap limit is a gap: it resets too, and is counted
    assert li["resets"] == a["restarts"] + a["gaps"] + a["time_jumps"]
    # every collision of the scenario (joint2 at 1.2 s, joint1 at 2.6 s of each 4 s loop) found, in order:
    # contact no later than collision (false alarms are a figure of tools/bench_live.py: a few per minute on
    # a live bus). Counts and order only: how fast the listener reacts is
    # a figure of tools/bench_live.py, not a property this machine's scheduling may decide
    score = got["detection_score"]
    assert sum(score[j]["collision"]["episodes"] for j in score) == 5
    for joint, levels in score.items():
        for level in ("contact", "collision"):
            assert levels[level]["missed"] == 0, (joint, level, levels)
        for contact, collision in zip(levels["contact"]["delays"], levels["collision"]["delays"], strict=True):
            assert 0.0 <= contact <= collision, (joint, levels)
    assert li["frames_sent"] >= a["cycles"]  # estimates went back on the bus (--send)
    samples = read_mcap(tmp_path / "live.mcap")
    assert len(samples) == a["cycles"] - 0 and samples.tau_ext_ref is not None
    assert main(["analyze", str(tmp_path / "live.mcap"), "--observer", "fto", "--no-plots",
                 "--out", str(tmp_path / "analysis")]) == 0


@pytest.mark.timeout(90)
def test_listener_reconnects_when_the_bridge_goes_away(tmp_path: Path) -> None:
    """Kill the bridge under a running listener, start it again on the same port: the listener counts the
    bus error, reconnects with back-off and estimates again. Every wait is on an event: the listener's
    announcement (``--send``: an ``FTO_ALARM`` frame at every connect) says it is on the bus, its estimate
    frames (one ``FTO_ESTIMATE_A`` per cycle) that it read every cycle sent."""
    import can
    import numpy as np

    from fto_fmi.live.protocol import load_dbc
    from fto_fmi.live.transmitter import encode_run, wait_for_frame

    db = load_dbc()
    alarm_id = db.get_message_by_name("FTO_ALARM").frame_id
    estimate_id = db.get_message_by_name("FTO_ESTIMATE_A").frame_id
    n = 300
    k = np.arange(n)
    cycles = encode_run(db, k * 1e-3, np.tile([0.1, 0.2], (n, 1)), np.zeros((n, 2)), np.ones((n, 2)), None)

    def send_cycles_once_heard(url: str) -> None:
        """Once the listener announced itself on the bridge at ``url``: the cycles (a 1 ms pause after each),
        then every cycle's estimate frame back (bounded waits)."""
        bus = can.Bus(interface="remote", channel=url)
        try:
            assert wait_for_frame(bus, alarm_id, 30.0), f"the listener did not announce itself on {url}"
            for c in cycles:
                for f in c:
                    bus.send(f)
                time.sleep(0.001)
            estimates, deadline = 0, time.monotonic() + 30
            while estimates < n and time.monotonic() < deadline:
                m = bus.recv(0.2)
                estimates += m is not None and m.arbitration_id == estimate_id
            assert estimates == n, f"{estimates} of {n} cycles estimated within 30 s"
        finally:
            bus.shutdown()

    bridge = Bridge(channel="arm").start()
    port = bridge.port
    listen_out = tmp_path / "listen.out"
    with open(listen_out, "wb") as out:
        listener = subprocess.Popen(_cli("listen", "-i", "remote", "-c", bridge.url, "--quiet", "--rate", "1000",
                                         "--send", "--summary", str(tmp_path / "s.json"), "--duration", "60"),
                                    stdout=out, stderr=subprocess.STDOUT)
    second = None
    try:
        send_cycles_once_heard(bridge.url)
        bridge.stop()            # the bus goes away under the listener
        second = Bridge(channel="arm", port=port).start()  # back on the same port: the listener reconnects
        send_cycles_once_heard(second.url)  # (its announcement on the new bridge: it reconnected)
        assert stop_process(listener, timeout=15) == 0, listen_out.read_text()
    finally:
        stop_process(listener)
        bridge.stop()
        if second is not None:
            second.stop()
    got = json.loads((tmp_path / "s.json").read_text())
    assert got["listener"]["bus_errors"] >= 1 and got["listener"]["reconnects"] >= 1
    assert got["assembler"]["cycles"] == 2 * n  # before the outage and after the reconnect, every one
    assert got["listener"]["resets"] >= 1     # the second run started over: observer re-initialised
