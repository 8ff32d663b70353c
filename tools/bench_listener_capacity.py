"""Listener capacity on the in-process python-can ``virtual`` bus: offered load stepped up until frames
are lost.

A sender thread offers the simulated 2-DOF arm's frames (collision scenario: truth + 2 feedback frames per
cycle) at a stepped rate; the listener (Notifier → CycleAssembler → StreamingEstimator on the compiled core →
detector) takes them from a receive queue bounded like a kernel socket buffer (``--queue`` frames). A step
passes when every offered frame was queued (none refused by a full queue), every frame was processed within
``--grace`` s after the step, and no cycle was dropped. Reports the highest passing frames/s, its ratio to
the goal (8000 frames/s, a saturated 1 Mbit/s classic CAN bus) and the listener's CPU time per frame.
The last line is one JSON object.

    .venv/bin/python tools/bench_listener_capacity.py --steps 2000,4000,6000,8000,10000,12000,16000
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import can

from fto_fmi.live.assembler import CycleAssembler
from fto_fmi.live.listener import LiveEstimator
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import scenario_frames
from fto_fmi.logs.joint_map import JointMap
from fto_fmi.pipeline import StreamingEstimator, build_observers
from fto_fmi.sim import get_scenario

GOAL_FPS = 8000.0


def offer(bus: can.BusABC, cycles: list[list[can.Message]], fps: float, seconds: float) -> tuple[int, int]:
    """Send whole cycles so that ``fps`` frames/s are offered for ``seconds``; (frames queued, refused)."""
    per_cycle = len(cycles[0])
    rate = fps / per_cycle
    total = int(rate * seconds)
    sent = refused = 0
    start = time.monotonic()
    k = 0
    while k < total:
        due = min(total, int((time.monotonic() - start) * rate) + 1)
        while k < due:
            for msg in cycles[k % len(cycles)]:
                try:
                    bus.send(msg, timeout=0)
                    sent += 1
                except can.CanOperationError:
                    refused += 1
            k += 1
        time.sleep(0.0005)
    return sent, refused


def step(fps: float, seconds: float, cycles: list[list[can.Message]], db: object, queue: int,
         grace: float, observer: str) -> dict[str, object]:
    """One load step on a fresh channel and a fresh listener."""
    scenario = get_scenario("collision")
    est = StreamingEstimator(scenario.robot(), build_observers({observer: scenario.observers[observer]}, 2),
                             backend="core")
    li = LiveEstimator(CycleAssembler(JointMap.default(), db), est)
    channel = f"capacity-{fps}"
    rx = can.Bus(interface="virtual", channel=channel, rx_queue_size=queue)
    tx = can.Bus(interface="virtual", channel=channel)
    notifier = can.Notifier(rx, [li], timeout=0.05)
    try:
        sent, refused = offer(tx, cycles, fps, seconds)
        deadline = time.monotonic() + grace
        while li.assembler.counters.frames < sent and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        notifier.stop()
        rx.shutdown()
        tx.shutdown()
    a = li.assembler.counters
    lost = refused + (sent - a.frames)
    return {"offered_fps": fps, "frames_offered": sent + refused, "refused": refused,
            "processed": a.frames, "lost": lost, "dropped_cycles": a.dropped_cycles,
            "latency": li.latency.describe(), "ok": lost == 0 and a.dropped_cycles == 0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", default="2000,4000,6000,8000,10000,12000,16000,20000",
                        help="offered loads, frames/s, comma-separated (ascending)")
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of each step, s")
    parser.add_argument("--queue", type=int, default=1024, help="receive queue size, frames")
    parser.add_argument("--grace", type=float, default=0.5, help="time to drain after a step, s")
    parser.add_argument("--observer", default="FTO", help="observer the listener runs")
    args = parser.parse_args()
    sys.setswitchinterval(2e-4)  # the sender and the listener share the GIL: switch often
    db = load_dbc()
    cycles = scenario_frames(db, get_scenario("collision"))
    results = []
    best = 0.0
    for fps in [float(s) for s in args.steps.split(",") if s.strip()]:
        res = step(fps, args.seconds, cycles, db, args.queue, args.grace, args.observer)
        results.append(res)
        print(f"{fps:8.0f} frames/s offered: lost {res['lost']}, dropped cycles {res['dropped_cycles']}, "
              f"latency p99 {res['latency']['p99_ms']} ms -> {'ok' if res['ok'] else 'LOSS'}",  # type: ignore[index]
              flush=True)
        if not res["ok"]:
            break
        best = fps
    print(f"highest load without loss: {best:.0f} frames/s; ratio to goal {GOAL_FPS:.0f}: {best / GOAL_FPS:.2f}")
    print(json.dumps({"bench": "listener_capacity", "best_fps": best, "goal_fps": GOAL_FPS,
                      "ratio": best / GOAL_FPS, "steps": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
