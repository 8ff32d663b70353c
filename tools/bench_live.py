"""Cross-process live benchmark: ``fto-fmi sim-arm`` and ``fto-fmi listen`` as separate processes on one
bus, at 1 kHz for 60 s: the 2-DOF arm (collision scenario, looped) or, with ``--robot panda``, the 7-DOF
Panda (``sim-arm --scenario panda_collision``, ``listen --robot panda``). The bus (``--interface``) is the
project's hub-less ``udp_loopback`` bus (default; a channel of its own per run) or ``remote``:
python-can-remote's server on 127.0.0.1 (the bridge), or both in one sitting (``--interface
udp_loopback,remote``).

Reports frames lost (goal 0), the latency from frame receive to estimate, p50 / p99 / max (2-DOF goal p99
<= 2 ms), the listener's lag behind the bus (bus time of the newest frame, or the host clock when it is
ahead, minus the time of the sample being estimated; Panda goal p99 <= 5 ms), the bus-to-estimate latency
(frame timestamp set by the bridge → estimate) and the detection delays.

The listener runs with ``--stop-when-idle``: it stops once it has read every frame the bridge still held
for it (``drain_s``: how long after the arm's last cycle that took; frames lost are then frames that never
arrived, not frames in flight when the listener was stopped). The CPU time of each process (the arm, the
listener, the bridge; ``getrusage`` of the children) is reported, and the listener's per cycle, which over
the bridge includes python-can-remote's client. Both the frame clock and the grid
clock (``listen --rate``) can be measured in one run (``--clocks frames,grid``); the ratio printed is p99 /
goal. The load average is reported with the figures. CPU per bus-second (``cpu_s_per_bus_s``: each
process's CPU-s over the seconds of cycles sent; the listener's and the bridge's include their start and the
listener's ``--stop-when-idle`` wait) is what a robot PC pays to run them.

``--compare`` runs each interface twice in one sitting, sim-arm waiting between cycles the old way
(``--idle-wait recv``: python-can's ``recv`` until the cycle is due) and the new way (``select`` on the bus's
descriptor), and prints the CPU-s per bus-second of each process, old / new.
The last line is one JSON object.

    .venv/bin/python tools/bench_live.py --seconds 60
    .venv/bin/python tools/bench_live.py --robot panda --clocks frames --seconds 60
    .venv/bin/python tools/bench_live.py --robot panda --clocks frames --interface udp_loopback,remote
    .venv/bin/python tools/bench_live.py --seconds 10 --clocks frames --interface udp_loopback,remote --compare
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from fto_fmi.live.bridge import Bridge, stop_process
from fto_fmi.live.udp_loopback import unused_channel

GOAL_P99_MS = 2.0
GOAL_LAG_P99_MS = 5.0
#: the buses --interface chooses from
INTERFACES = ("udp_loopback", "remote")
#: robot → (sim-arm scenario, extra listen arguments)
ROBOTS = {"planar2": ("collision", []), "panda": ("panda_collision", ["--robot", "panda"])}


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())", *args]


def _wait_for(path: Path, text: str, proc: subprocess.Popen, timeout: float) -> None:  # type: ignore[type-arg]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            raise SystemExit(f"listener exited early: {path.read_text(errors='replace')}")
        time.sleep(0.05)
    raise SystemExit(f"listener not ready after {timeout} s")


#: s without frames after which the listener stops (it has read everything the bridge held for it)
IDLE_S = 3.0
#: sim-arm may take this many times the run's length (+ 120 s) to send it before the run is given up
SIM_LIMIT_FACTOR = 3
#: s the listener may take after the arm's last cycle to read what is still queued, before it is stopped
DRAIN_LIMIT_S = 120.0


def _children_cpu() -> float:
    """CPU seconds (user + system) of the children waited for so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


@contextmanager
def _bus(interface: str) -> Iterator[str]:
    """The channel of a bus of ``interface`` for one run (the bridge started and stopped around it)."""
    if interface == "remote":
        with Bridge(channel="bench") as bridge:
            yield bridge.url
    else:
        yield unused_channel()


def run_once(seconds: float, rate: float, clock: str, observer: str, work: Path,
             robot: str = "planar2", interface: str = "udp_loopback", idle_wait: str = "select",
             send: bool = False) -> dict[str, object]:
    """One sim-arm → bus → listen run; the listener's summary and the transmitter's counts. ``idle_wait``:
    sim-arm's ``--idle-wait``; ``send``: the listener sends its estimates and alarms back (``listen --send``,
    as the cross-process tests run it)."""
    scenario, robot_args = ROBOTS[robot]
    extra = (["--rate", str(rate)] if clock == "grid" else []) + robot_args + (["--send"] if send else [])
    load = [os.getloadavg()[0]]
    cpu0 = _children_cpu()
    with _bus(interface) as channel:
        out_path = work / f"listen-{clock}.out"
        with open(out_path, "wb") as out:
            listener = subprocess.Popen(_cli("listen", "-i", interface, "-c", channel, "--quiet", "--observer",
                                             observer, "--stop-when-idle", str(IDLE_S),
                                             "--summary", str(work / f"listen-{clock}.json"), *extra),
                                        stdout=out, stderr=subprocess.STDOUT)
        try:
            _wait_for(out_path, "listen: ", listener, 60)
            try:
                subprocess.run(_cli("sim-arm", "-i", interface, "-c", channel, "--scenario", scenario, "--loop",
                                    "--duration", str(seconds), "--rate", str(rate), "--idle-wait", idle_wait,
                                    "--summary", str(work / f"sim-{clock}.json")),
                               check=True, capture_output=True, timeout=SIM_LIMIT_FACTOR * seconds + 120)
            except subprocess.TimeoutExpired:  # the arm fell so far behind that it never finished: a result too
                limit = SIM_LIMIT_FACTOR * seconds + 120
                return {"robot": robot, "interface": interface, "clock": clock, "load_avg_1min":
                        [round(x, 2) for x in (*load, os.getloadavg()[0])],
                        "error": f"sim-arm did not send its {seconds:g} s of cycles within {limit:g} s"}
            sent_at = time.monotonic()
            cpu_sim = _children_cpu() - cpu0
            load.append(os.getloadavg()[0])
            try:
                listener.wait(DRAIN_LIMIT_S + IDLE_S)
                drained = True
            except subprocess.TimeoutExpired:
                drained = False
            drain_s = max(0.0, time.monotonic() - sent_at - IDLE_S)
        finally:
            stop_process(listener, timeout=20)
        cpu_listener = _children_cpu() - cpu0 - cpu_sim
    cpu_bridge = _children_cpu() - cpu0 - cpu_sim - cpu_listener
    got = json.loads((work / f"listen-{clock}.json").read_text())
    sent = json.loads((work / f"sim-{clock}.json").read_text())
    score = got["detection_score"] or {}
    delays = [min((d for d in (score[j]["contact"]["delays"][k], score[j]["collision"]["delays"][k])
                   if d is not None), default=None)
              for j in score for k in range(score[j]["collision"]["episodes"])]
    false_alarms = sum(score[j][lvl]["false_alarms"] for j in score for lvl in ("contact", "collision"))
    return {"robot": robot, "interface": interface, "clock": clock, "frames_sent": sent["frames"],
            "frames_received": got["assembler"]["frames"],
            "frames_lost": sent["frames"] - got["assembler"]["frames"],
            "dropped_cycles": got["assembler"]["dropped_cycles"], "late_send_cycles": sent["late_cycles"],
            "rx_overflows": got["listener"].get("rx_overflows"), "estimates": got["listener"]["estimates"],
            "worst_send_lateness_ms": round(sent["max_lateness"] * 1e3, 3),
            "latency": got["latency"], "bus_latency": got["bus_latency"], "lag": got.get("lag"),
            "lag_warnings": got["listener"].get("lag_warnings"),
            "unreliable_alarms": got["listener"].get("unreliable_alarms"),
            "load_avg_1min": [round(x, 2) for x in load],
            "drained": drained, "drain_s": round(drain_s, 2), "sim_arm_elapsed_s": round(sent["elapsed_s"], 2),
            "listener_duration_s": round(float(got["listener"].get("duration_s") or 0.0), 2),
            "idle_wait": idle_wait, "listener_sends": send,
            "cpu_s": {"sim_arm": round(cpu_sim, 2), "listener": round(cpu_listener, 2), "bridge": round(cpu_bridge, 2)},
            "cpu_s_per_bus_s": {"sim_arm": round(cpu_sim / seconds, 3), "listener": round(cpu_listener / seconds, 3),
                                "bridge": round(cpu_bridge / seconds, 3)},
            "listener_cpu_us_per_cycle": round(cpu_listener / max(1, got["listener"]["estimates"]) * 1e6, 1),
            "sim_arm_cpu_us_per_cycle": round(cpu_sim / max(1, sent["cycles"]) * 1e6, 1),
            "detection_delays_ms": [None if d is None else round(d * 1e3, 1) for d in delays],
            "detections": sum(d is not None for d in delays), "episodes": len(delays),
            "false_alarms": false_alarms}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="transmit time per run, default 60 s")
    parser.add_argument("--rate", type=float, default=1000.0, help="cycle rate, default 1000 Hz")
    parser.add_argument("--clocks", default="grid,frames",
                        help="cycle clocks to measure side by side: grid (listen --rate), frames (default both)")
    parser.add_argument("--observer", default="FTO", help="observer(s) of the listener, default FTO")
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="planar2",
                        help="planar2 (2-DOF collision run, default) or panda (7-DOF panda_collision run)")
    parser.add_argument("--interface", default="udp_loopback",
                        help="bus(es), comma-separated, run one after the other: udp_loopback (the project's "
                             "hub-less loopback bus, default) or remote (python-can-remote's bridge)")
    parser.add_argument("--compare", action="store_true",
                        help="each interface with sim-arm's old idle wait (recv) and the new one (select), "
                             "CPU-s per bus-second old / new")
    parser.add_argument("--send", action="store_true",
                        help="the listener sends estimates and alarms back (listen --send), as the tests run it")
    args = parser.parse_args()
    interfaces = [i.strip() for i in args.interface.split(",") if i.strip()]
    if not interfaces or any(i not in INTERFACES for i in interfaces):
        parser.error(f"--interface: choose from {', '.join(INTERFACES)}, got {args.interface!r}")
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_live.") as tmp:
        waits = ("recv", "select") if args.compare else ("select",)
        for interface, clock, wait in [(i, c.strip(), w) for i in interfaces for c in args.clocks.split(",")
                                       if c.strip() for w in waits]:
            res = run_once(args.seconds, args.rate, clock, args.observer, Path(tmp), args.robot, interface, wait,
                           args.send)
            runs.append(res)
            if "error" in res:
                print(f"[{interface} {clock}] {res['error']}; load {res['load_avg_1min']}", flush=True)
                continue
            lat = res["latency"]
            lag = res["lag"] or {}
            print(f"[{interface} {clock} idle-wait {wait}] frames sent {res['frames_sent']}, "
                  f"lost {res['frames_lost']}, "
                  f"dropped cycles "
                  f"{res['dropped_cycles']} (kernel drops {res['rx_overflows']}); latency receive->estimate p50 "
                  f"{lat['p50_ms']} ms, p99 "  # type: ignore[index]
                  f"{lat['p99_ms']} ms, max {lat['max_ms']} ms; p99/goal = "  # type: ignore[index]
                  f"{lat['p99_ms'] / GOAL_P99_MS:.3f}; bus->estimate p99 {res['bus_latency']['p99_ms']} ms; "  # type: ignore[index]
                  f"detections {res['detections']}/{res['episodes']}, delays {res['detection_delays_ms']} ms, "
                  f"false alarms {res['false_alarms']}; "
                  f"lag behind the bus p50 {lag.get('p50_ms')} ms, p99 {lag.get('p99_ms')} ms, max "  # type: ignore[union-attr]
                  f"{lag.get('max_ms')} ms; read everything {res['drain_s']} s after the arm stopped; CPU s "
                  f"{res['cpu_s']} ({res['cpu_s_per_bus_s']} per bus-second), listener "
                  f"{res['listener_cpu_us_per_cycle']} µs/cycle, sim-arm "
                  f"{res['sim_arm_cpu_us_per_cycle']} µs/cycle; load "
                  f"{res['load_avg_1min']}",  # type: ignore[union-attr]
                  flush=True)
    if args.robot == "panda":
        ok = all("error" not in r and r["frames_lost"] == 0 and r["lag"] is not None
                 and r["lag"]["p99_ms"] <= GOAL_LAG_P99_MS for r in runs)  # type: ignore[index]
    else:
        ok = all("error" not in r and r["frames_lost"] == 0 and r["latency"]["p99_ms"] <= GOAL_P99_MS
                 for r in runs)  # type: ignore[index]
    ratios = {}
    if args.compare:  # old / new CPU per bus-second, per interface and clock, per process
        for old in (r for r in runs if r.get("idle_wait") == "recv" and "error" not in r):
            new = next((r for r in runs if r.get("idle_wait") == "select" and "error" not in r
                        and r["interface"] == old["interface"] and r["clock"] == old["clock"]), None)
            if new is None:
                continue
            a, b = old["cpu_s_per_bus_s"], new["cpu_s_per_bus_s"]  # type: ignore[index]
            key = f"{old['interface']}/{old['clock']}"
            ratios[key] = {p: (round(a[p] / b[p], 3) if b[p] > 0 else None) for p in a}  # type: ignore[index]
            ratios[key]["total"] = round(sum(a.values()) / max(1e-9, sum(b.values())), 3)  # type: ignore[union-attr]
            print(f"[{key}] CPU-s per bus-second old (recv) {a} -> new (select) {b}; old/new {ratios[key]}; "
                  f"load {old['load_avg_1min']} / {new['load_avg_1min']}", flush=True)
    print(json.dumps({"bench": "live", "robot": args.robot, "interfaces": interfaces, "seconds": args.seconds,
                      "rate_hz": args.rate, "compare": args.compare, "cpu_ratio_old_over_new": ratios,
                      "goal_p99_ms": GOAL_P99_MS, "goal_lag_p99_ms": GOAL_LAG_P99_MS, "runs": runs,
                      "goal_met": ok}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
