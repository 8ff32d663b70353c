"""``fto-fmi listen`` and ``fto-fmi sim-arm`` import nothing while they are on the bus: across processes on the
udp_loopback bus, the listener recording (MCAP and frame log) and sending alarms, the arm reacting to them
(contact scenario, ``--reflex retract``). A module imported on first use in the receive or send loop stalls it
for its import time (numpy.ma: ≈ 40 ms, zstandard on the recorder's first chunk) while frames arrive; each
command is started through :mod:`late_imports`, which lists every module imported during its loop. The CLI
imports a subcommand's modules only when the subcommand runs, so nothing else does it for them earlier."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fto_fmi.live.bridge import stop_process
from fto_fmi.live.udp_loopback import unused_channel

DRIVER = Path(__file__).with_name("late_imports.py")
RATE = "500"


@pytest.mark.timeout(120)
def test_listener_and_arm_import_nothing_while_on_the_bus(tmp_path: Path) -> None:
    channel = unused_channel()
    bus = ["-i", "udp_loopback", "-c", channel, "--rate", RATE]
    with open(tmp_path / "listen.out", "wb") as out:
        listener = subprocess.Popen(
            [sys.executable, str(DRIVER), str(tmp_path / "listen.late"), "fto_fmi.live.listener:run", "listen",
             *bus, "--send", "--quiet", "--record", str(tmp_path / "live.mcap"), "--log-frames",
             str(tmp_path / "frames.log"), "--duration", "60", "--stop-when-idle", "1"],
            stdout=out, stderr=subprocess.STDOUT)
    try:
        sim = subprocess.run(
            [sys.executable, str(DRIVER), str(tmp_path / "sim.late"), "fto_fmi.live.transmitter:Transmitter.run",
             "sim-arm", *bus, "--scenario", "contact", "--reflex", "retract", "--duration", "4", "--json",
             "--wait-for-listener", "40"], capture_output=True, text=True, timeout=90)
        assert sim.returncode == 0, sim.stdout + sim.stderr
        assert listener.wait(timeout=60) == 0, (tmp_path / "listen.out").read_text()
    finally:
        stop_process(listener)
    assert json.loads(sim.stdout)["reflexes"] >= 1  # the arm read the listener's alarm: both loops ran through
    listened = json.loads((tmp_path / "listen.late").read_text())
    sent = json.loads((tmp_path / "sim.late").read_text())
    assert listened == {"late_imports": [], "exit_code": 0}
    assert sent == {"late_imports": [], "exit_code": 0}
