"""The live path on a real SocketCAN socket: ``vcan`` interfaces in one User-Mode Linux guest
(:mod:`fto_fmi.uml`), ``sim-arm`` and ``listen`` as processes in it, ``candump``/``cansend``/``cangen``
(Debian's can-utils, a capture no one here wrote) beside them, and the captures analysed on the host.

One guest runs every scenario (one boot; each scenario is one command of it, on its own interface; four
Python processes in all, as each costs seconds to start in the guest):

- ``main`` (vcan0, classic CAN): ``listen --send --record`` and ``sim-arm`` at :data:`RATE` Hz with
  ``candump -l`` capturing — every cycle estimated, the estimates and events those of ``analyze`` of the
  capture;
- ``queue`` (vcan1, CAN FD, ``txqueuelen`` 10 drained by a token bucket of 250 FD frames/s): ``sim-arm --fd``
  meets a full transmit queue (``ENOBUFS``) and retries; the kernel's drop count equals sim-arm's count,
  and ``candump``'s capture of the FD frames holds every cycle;
- ``faults`` (vcan2, CAN FD): the listener on the queue run's FD frames replayed by ``canplayer``; error
  frames from ``cansend``, foreign frames and over-long FD frames from ``cangen``, and the interface taken
  down and up under the running listener, which reconnects and estimates the second replay.

Skipped, with the reason, only where the guest cannot start (no UML kernel, busybox or can-utils).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fto_fmi import uml
from fto_fmi.cli import main

RATE = 500         #: Hz, the main scenario's cycle rate (≥ 500 Hz: the issue's floor)
SECONDS = 3.0      #: s of the collision scenario in the main run (both collisions: 1.2 s and 2.6 s)
IDLE = 1.5         #: s of silence after which each listener stops (every queued frame read first)
QUEUE_RATE, QUEUE_SECONDS = 500, 0.2   #: the full-queue run: 101 cycles offered at 1500 frames/s …
BUCKET = "144kbit"  #: … into a queue drained at 18 000 B/s = 250 CAN FD frames (72 B) per second
ERROR_FRAMES = {  # cansend frames with CAN_ERR_FLAG (0x20000000) | class bits, linux/can/error.h
    "20000040#0000000000000000": ["bus_off"],
    "20000004#0004000000000000": ["controller"],
    "20000088#0000020000000000": ["protocol", "bus_error"],
}
FOREIGN, LONG_FD = 20, 5   #: cangen frames with an ID no one maps / FD frames of 12 bytes on JOINT1's ID

LISTEN = ("fto-fmi listen -i socketcan -c {itf} --quiet --send --summary {name}-listen.json "
          f"--stop-when-idle {IDLE}")
ARM = "fto-fmi sim-arm -i socketcan -c {itf} --wait-for-listener 120 --summary {name}-arm.json"

MAIN = f"""
mkdir -p cap-main && (cd cap-main && exec candump -l -r 8388608 vcan0) & CP=$!
{LISTEN.format(itf="vcan0", name="main")} --record main.mcap > main-listen.out 2>&1 & LP=$!
{ARM.format(itf="vcan0", name="main")} --rate {RATE} --duration {SECONDS} > main-arm.out 2>&1
echo $? > main-arm.rc
wait $LP; echo $? > main-listen.rc
kill -INT $CP; wait $CP
"""

QUEUE = f"""
tc qdisc add dev vcan1 root handle 1: tbf rate {BUCKET} burst 288 limit 720 || exit 11
tc qdisc add dev vcan1 parent 1:1 handle 10: pfifo || exit 12
mkdir -p cap-queue && (cd cap-queue && exec candump -l -r 8388608 vcan1) & CP=$!
sleep 0.2
fto-fmi sim-arm -i socketcan -c vcan1 --fd --rate {QUEUE_RATE} --duration {QUEUE_SECONDS} \
  --summary queue-arm.json > queue-arm.out 2>&1
echo $? > queue-arm.rc
sleep 0.5; kill -INT $CP; wait $CP
tc -s qdisc show dev vcan1 > queue-qdisc.txt
ip -details link show vcan1 > queue-link.txt
"""

_SENDS = "\n".join(f"cansend vcan2 {frame}; sleep 0.05" for frame in ERROR_FRAMES)
ALARM_ID = 0x080  #: FTO_ALARM of arm.dbc (test_the_alarm_id_is_the_dbcs)
#: candump on vcan2 until the listener's next FTO_ALARM frame (its announcement at every connect, or its 1 s
#: heartbeat while connected: either way it reads the bus), bounded
_HEARD = f"timeout 60 candump -n 1 vcan2,{ALARM_ID:03X}:7FF > /dev/null"
#: s the listener gets to read the second replay before SIGINT (a count of its estimate frames cannot stand
#: in: the guest, stalled inside a cycle, may cost the odd cycle, and the count would then never come)
DRAIN = 2.0
# the arm's CAN FD frames of the queue run (101 cycles), replayed by canplayer before the interface goes
# down and again after it came back; the replays start once the listener announced itself on the bus (at
# start and after the interface came back: its FTO_ALARM frame), not after a fixed time
FAULTS = f"""
{_HEARD} & AP=$!
{LISTEN.format(itf="vcan2", name="faults").split(" --stop-when-idle")[0]} --fd > faults-listen.out 2>&1 & LP=$!
wait $AP || exit 20
canplayer -I cap-queue/candump-*.log vcan2=vcan1 || exit 21
{_SENDS}
cangen vcan2 -I 555 -L 8 -n {FOREIGN} -g 1
cangen vcan2 -f -I 101 -L 12 -n {LONG_FD} -g 1
sleep 0.2
ip link set vcan2 down; echo down > faults-down.txt
canplayer -I cap-queue/candump-*.log vcan2=vcan1 2> faults-replay-down.err; echo $? > faults-replay-down.rc
sleep 0.5
ip link set vcan2 up; echo up > faults-up.txt
{_HEARD} || exit 23
canplayer -I cap-queue/candump-*.log vcan2=vcan1 || exit 22
sleep {DRAIN}; kill -INT $LP
wait $LP; echo $? > faults-listen.rc
"""

HARNESS = "ip -details link show vcan0 > harness-link.txt; echo from-the-guest; echo to-stderr >&2; exit 3"

SCENARIOS = {"harness": HARNESS, "main": MAIN, "queue": QUEUE, "faults": FAULTS}


def _missing() -> str | None:
    reason = uml.unavailable_reason()
    if reason is None:
        for tool in ("candump", "cansend", "cangen", "tc"):
            if shutil.which(tool) is None:
                return f"{tool} is not installed (can-utils / iproute2); install as root with: {uml.INSTALL_HINT}"
    return reason


@pytest.fixture(scope="module")
def guest() -> Iterator[tuple[uml.GuestRun, Path]]:
    reason = _missing()
    if reason is not None:
        pytest.skip(reason)
    # a folder of this module's own (not pytest's numbered ones, which a concurrent pytest may rotate away)
    share = Path(tempfile.mkdtemp(prefix="fto-uml-test-"))
    try:
        yield _boot(share)
    finally:
        if not os.environ.get("FTO_UML_TEST_KEEP"):  # set it to look at the guest's files afterwards
            shutil.rmtree(share, ignore_errors=True)


def _boot(share: Path) -> tuple[uml.GuestRun, Path]:
    interfaces = [uml.Interface("vcan0"), uml.Interface("vcan1", mtu=uml.CANFD_MTU, txqueuelen=10),
                  uml.Interface("vcan2", mtu=uml.CANFD_MTU)]
    try:
        run = uml.run_guest(list(SCENARIOS.values()), share, interfaces=interfaces,
                            modules=["net/sched/sch_tbf"], timeout=400, command_timeout=150)
    except uml.GuestUnavailable as exc:
        pytest.skip(str(exc))
    assert run.powered_off, run.failure()
    (share / "guest-times.json").write_text(json.dumps(  # for whoever wonders where the time went
        {"boot_s": run.boot_s, "elapsed_s": run.elapsed_s,
         "commands_s": {name: c.seconds for name, c in zip(SCENARIOS, run.commands, strict=True)}}))
    return run, share


def _result(guest: tuple[uml.GuestRun, Path], name: str) -> uml.CommandResult:
    run, _ = guest
    res = run.commands[list(SCENARIOS).index(name)]
    assert res.returncode is not None, f"{name}: did not finish: {res.stderr[-500:]}"
    return res


def _json(share: Path, name: str) -> dict:  # type: ignore[type-arg]
    path = share / name
    assert path.exists(), f"{name} missing; outputs: " + " | ".join(
        p.read_text(errors="replace")[-400:] for p in sorted(share.glob("*.out")))
    return json.loads(path.read_text())  # type: ignore[no-any-return]


def _rc(share: Path, name: str) -> int:
    return int((share / f"{name}.rc").read_text().strip())


def _capture(share: Path, folder: str) -> Path:
    logs = sorted((share / folder).glob("candump-*.log"))
    assert len(logs) == 1, f"{folder}: {logs}"
    return logs[0]


def test_harness_returns_exit_codes_outputs_and_files(guest) -> None:  # noqa: ANN001
    run, share = guest
    res = _result(guest, "harness")
    assert (res.returncode, res.stdout, res.stderr) == (3, "from-the-guest\n", "to-stderr\n")
    link = (share / "harness-link.txt").read_text()
    assert "vcan0:" in link and "mtu 16 " in link and "state UNKNOWN" in link and "link/can" in link
    assert run.boot_s is not None and run.boot_s > 0
    assert not list(share.glob(".fto-uml-*")), "control files left behind"


def test_sim_arm_and_listener_on_socketcan_estimate_every_cycle(guest) -> None:  # noqa: ANN001
    _, share = guest
    _result(guest, "main")
    arm, got = _json(share, "main-arm.json"), _json(share, "main-listen.json")
    assert _rc(share, "main-arm") == 0 and _rc(share, "main-listen") == 0
    n = int(round(SECONDS * RATE)) + 1
    assert arm["cycles"] == n and arm["frames"] == 3 * n and arm["send_errors"] == 0 and arm["queue_full"] == 0
    a, li = got["assembler"], got["listener"]
    assert a["frames"] == arm["frames"], "frames lost on the socket"
    assert a["dropped_cycles"] == 0 and a["unknown_ids"] == 0 and li["rx_overflows"] == 0
    # every frame is in an estimated cycle: the arm's joint map closes a tick on its last feedback frame, so a
    # stall of the guest inside a cycle cannot split it
    assert a["cycles"] == n and a["unassigned_frames"] == 0 and a["ambiguous_frames"] == 0, a
    assert li["estimates"] == a["cycles"] and li["frames_sent"] >= n  # an estimate frame per cycle went back on vcan0
    assert "socketcan channel 'vcan0'" in (share / "main-listen.out").read_text()


def test_live_estimates_and_events_equal_analyze_of_the_candump_capture(guest, tmp_path: Path) -> None:  # noqa: ANN001
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, share = guest
    _result(guest, "main")
    got = _json(share, "main-listen.json")
    log = _capture(share, "cap-main")
    assert main(["analyze", str(log), "--observer", "fto", "--no-plots", "--no-overlay", "--out",
                 str(tmp_path / "a")]) == 0
    out = next(p for p in (tmp_path / "a").iterdir() if p.is_dir())
    import pyarrow.parquet as pq

    table = pq.read_table(out / "estimates.parquet").to_pydict()
    cols = ["FTO_tau_ext_joint1 [N*m]", "FTO_tau_ext_joint2 [N*m]"]
    live = []
    with open(share / "main.mcap", "rb") as fh:
        for _, _, _, ros in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/fto/FTO/tau_ext"]):
            live.append(list(ros.effort))
    batch = np.array([table[c] for c in cols]).T
    assert len(live) == got["assembler"]["cycles"] == batch.shape[0]
    assert np.array_equal(np.array(live), batch), "live estimates differ from analyze of the capture"
    fto = json.loads((out / "summary.json").read_text())["observers"]["FTO"]
    online = got["detections"]
    offline = fto["events"]  # the summary lists the first 100
    assert online and fto["events_total"] == len(online) and online[:len(offline)] == offline  # to the bit


def test_full_transmit_queue_is_counted_and_retried_not_lost(guest, tmp_path: Path) -> None:  # noqa: ANN001
    from fto_fmi.logs.canlog import read_can_log

    _, share = guest
    res = _result(guest, "queue")
    assert res.returncode == 0, res.stderr
    arm = _json(share, "queue-arm.json")
    n = int(round(QUEUE_SECONDS * QUEUE_RATE)) + 1
    assert _rc(share, "queue-arm") == 0, (share / "queue-arm.out").read_text()
    assert arm["cycles"] == n and arm["frames"] == 3 * n and arm["send_errors"] == 0
    assert arm["queue_full"] > 0 and arm["retried_frames"] > 0
    assert "full transmit queue" in (share / "queue-arm.out").read_text()
    link = (share / "queue-link.txt").read_text()
    assert "qlen 10" in link and "mtu 72 " in link
    qdisc = (share / "queue-qdisc.txt").read_text()
    pfifo = qdisc[qdisc.index("qdisc pfifo"):]
    dropped = int(pfifo.split("dropped ")[1].split(",")[0])
    # every frame the queue refused, sim-arm counted (and retried): ENOBUFS answers, plus one per sendmmsg
    # that stopped at a refused frame (that call reports the frames sent, the frame's errno is lost)
    assert dropped == arm["queue_full"] + arm["cut_short"], qdisc
    log = _capture(share, "cap-queue")
    fd_lines = [ln for ln in log.read_text().splitlines() if "##" in ln]  # candump: CAN FD as ID##<flags><data>
    assert len(fd_lines) == 3 * n and all(int(ln.split("##")[1][0], 16) & 1 for ln in fd_lines)  # BRS set
    samples = read_can_log(log)  # the default joint map, python-can's candump reader
    assert len(samples) == n  # every cycle reached the bus in the end, in order


def test_error_frames_foreign_frames_and_interface_down_up(guest) -> None:  # noqa: ANN001
    _, share = guest
    res = _result(guest, "faults")
    assert res.returncode == 0 and (share / "faults-up.txt").exists(), res.stderr
    got = _json(share, "faults-listen.json")
    li, a = got["listener"], got["assembler"]
    cycles = int(round(QUEUE_SECONDS * QUEUE_RATE)) + 1  # one replay of the queue run's capture
    assert _rc(share, "faults-listen") == 0
    assert li["error_frames"] == len(ERROR_FRAMES) == a["error_frames"]
    want: dict[str, int] = {}
    for classes in ERROR_FRAMES.values():
        for c in classes:
            want[c] = want.get(c, 0) + 1
    assert got["error_classes"] == want
    assert [e["class"] for e in got["events"] if e["kind"] == "bus_error_frame"] == list(want)
    assert a["unknown_ids"] == FOREIGN and a["bad_dlc"] == LONG_FD
    # the arm's frames came as CAN FD frames (and cangen's long ones)
    assert li["fd_frames"] == a["frames"] - FOREIGN - len(ERROR_FRAMES)
    # down: canplayer cannot send (ENETDOWN) …
    assert _rc(share, "faults-replay-down") != 0
    # … the listener saw the bus fail, reconnected, and estimated the replay after the gap (observer reset)
    assert li["bus_errors"] >= 1 and li["reconnects"] >= 1
    # both replays estimated (replayed by a user-space tool in a loaded guest: a stall inside a cycle may
    # still cost the odd cycle, which the assembler counts)
    assert li["estimates"] == a["cycles"] and a["cycles"] >= 1.5 * cycles, a
    resets = [e for e in got["events"] if e["kind"] == "observer_reset"]
    assert "gap" in [e["reason"] for e in resets] and a["gaps"] >= 1


def test_the_alarm_id_is_the_dbcs() -> None:
    """The ID the faults scenario's candump waits on is the listener's alarm frame."""
    from fto_fmi.live.protocol import load_dbc

    assert load_dbc().get_message_by_name("FTO_ALARM").frame_id == ALARM_ID
