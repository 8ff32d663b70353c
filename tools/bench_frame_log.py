"""CPU per frame of ``listen --log-frames`` (python-can's writers behind :class:`fto_fmi.live.frame_log.FrameLog`)
beside the listener's own CPU per frame, in one process: the frames of the simulated collision run fed to a
fresh :class:`~fto_fmi.live.listener.LiveEstimator` (no bus, no threads), then to a frame log per format.

    .venv/bin/python tools/bench_frame_log.py --seconds 2 --formats .blf,.asc,.log

Prints one line per format (µs CPU per frame, ratio to the listener's) and ends with the figures as ONE
JSON object on the last line. CPU time (``time.process_time``), best of ``--repeat``; the load is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import can

from fto_fmi.can.joint_map import JointMap
from fto_fmi.live.assembler import CycleAssembler
from fto_fmi.live.frame_log import FrameLog
from fto_fmi.live.listener import LiveEstimator
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import scenario_frames
from fto_fmi.pipeline import StreamingEstimator, build_observers
from fto_fmi.sim import get_scenario


def _frames(seconds: float) -> list[can.Message]:
    db = load_dbc()
    scenario = replace(get_scenario("collision"), duration=seconds)
    return [f for cycle in scenario_frames(db, scenario) for f in cycle]


def listener_us(frames: list[can.Message], repeat: int) -> float:
    """Best CPU µs per frame of a fresh listener (FTO, compiled core)."""
    db, scenario = load_dbc(), get_scenario("collision")
    best = float("inf")
    for _ in range(repeat):
        est = StreamingEstimator(scenario.robot(), build_observers(("FTO",), 2), backend="core")
        li = LiveEstimator(CycleAssembler(JointMap.default(), db), est, lag_host=False)
        t = time.process_time()
        for f in frames:
            li.on_message_received(f)
        best = min(best, time.process_time() - t)
    return best / len(frames) * 1e6


def frame_log_us(frames: list[can.Message], suffix: str, folder: Path, repeat: int) -> float:
    """Best CPU µs per frame of a frame log in ``suffix``'s format, closing (finishing the file) included."""
    best = float("inf")
    for k in range(repeat):
        log = FrameLog(folder / f"run{k}{suffix}")
        t = time.process_time()
        for f in frames:
            log.write(f)
        log.close()
        best = min(best, time.process_time() - t)
    return best / len(frames) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="seconds of the 1 kHz run (3 frames a cycle)")
    parser.add_argument("--formats", default=".blf,.asc,.log,.csv,.trc", help="comma-separated suffixes")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    frames = _frames(args.seconds)
    load = os.getloadavg()[0]
    base = listener_us(frames, args.repeat)
    print(f"{len(frames)} frames; load {load:.2f}; listener {base:.2f} µs CPU per frame")
    out: dict[str, object] = {"bench": "frame_log", "frames": len(frames), "load": round(load, 2),
                              "listener_us_per_frame": round(base, 3)}
    with tempfile.TemporaryDirectory() as tmp:
        for suffix in [s.strip() for s in args.formats.split(",") if s.strip()]:
            us = frame_log_us(frames, suffix, Path(tmp), args.repeat)
            print(f"  --log-frames {suffix:7s} {us:6.2f} µs CPU per frame, {us / base:.2f} × the listener's")
            out[f"{suffix.lstrip('.')}_us_per_frame"] = round(us, 3)
            out[f"{suffix.lstrip('.')}_ratio"] = round(us / base, 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
