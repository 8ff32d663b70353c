"""CPU per cycle of the live listener, in process (no bus, no threads): the frames of a simulated run fed
straight into ``LiveEstimator.on_message_received`` (assembler → estimator → detection → lag), for the 2-DOF
arm (collision scenario, FTO) and the 7-DOF Panda (panda_collision, FTO).

Both paths that stay callable run side by side in this one process:

- **fast**: the joint map's signals through the precompiled extractors (``fto_fmi.can.fastdecode``), the
  assembler's fast paths of edge "closes" (``CycleAssembler(fast=True)``) and one C call per sample for the
  terms and every observer (``fto_fmi.sample_step``);
- **fast, ctypes step**: the same with the sample step through ctypes (``fast_step=False``, the path before
  the CPython-API step ``fto_fmi._fto_step``);
- **generic**: every frame through cantools and the assembler's generic code
  (``CycleAssembler(decode="cantools", fast=False)``) and the generic per-sample path
  (``StreamingEstimator(one_call=False)``: ``terms_from_arrays`` + one ``Stream.step`` per observer).

Figures: best of ``--repeat`` runs of process CPU time / cycles (µs), the generic/fast ratio, one sample from
Python through the C core (``StreamingEstimator.step`` through the CPython-API step and through ctypes, their
ratio, and each bare call; CPU µs; checked bit-identical on 2000 random samples), and the load average.
The estimate frames a listener sends back every cycle (``listen --send``) are timed both ways too: through
cantools (``protocol.estimate_frames``, the way before) and through the grouped encoder the listener uses now
(``fast_frames.GroupedEncoder``), CPU µs per cycle, their ratio, the frames checked equal.
The recorder (``listen --record``) is timed both ways too: each cycle handed to its writer thread on its own
(``McapRecorder(hand_over=1)``, the way before: a queue put, a wake-up of the writer and a hand-over of the
GIL per cycle) and in batches (the default ``hand_over``), process CPU µs per cycle with the writer's
encoding (the same both ways), their ratio, the two files checked byte-identical.
Goal: ≤ 200 µs per Panda cycle, ≤ 5 µs per C sample call. The last line is one JSON object.

    .venv/bin/python tools/bench_listener_cpu.py --seconds 4
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import can
import numpy as np

from fto_fmi.can.assembler import CycleAssembler
from fto_fmi.can.joint_map import JointMap
from fto_fmi.live.listener import LiveEstimator
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import scenario_for, scenario_frames
from fto_fmi.pipeline import StreamingEstimator, build_observers

GOAL_PANDA_US = 200.0
GOAL_SAMPLE_US = 5.0
PERIOD = 1e-3


def _setup(robot_name: str, seconds: float, db: Any) -> tuple[Any, JointMap, Any, list[can.Message]]:
    if robot_name == "panda":
        from fto_fmi.robots.select import robot_from_args

        scenario = scenario_for("panda_collision", duration=seconds)
        robot = robot_from_args("panda")
        jm = JointMap.mit_arm(robot.joint_names)

        def observers() -> Any:
            return build_observers(["FTO"], 7)
    else:
        scenario = scenario_for("collision", duration=seconds)
        robot = scenario.robot()
        jm = JointMap.default()

        def observers() -> Any:
            return build_observers({"FTO": scenario.observers["FTO"]}, 2)
    frames = [can.Message(timestamp=1000.0 + k * PERIOD + i * 1e-5, arbitration_id=f.arbitration_id,
                          data=f.data, is_extended_id=False)
              for k, cycle in enumerate(scenario_frames(db, scenario)) for i, f in enumerate(cycle)]
    return robot, jm, observers, frames


def per_cycle_us(robot: Any, jm: JointMap, observers: Any, frames: list[can.Message], db: Any, fast: bool,
                 repeat: int, capi: bool = True) -> tuple[float, LiveEstimator]:
    """Best CPU µs per cycle over ``repeat`` fresh listeners (``capi``: the sample step through the
    CPython-API module, else through ctypes)."""
    best, li = np.inf, None
    for _ in range(repeat):
        est = StreamingEstimator(robot, observers(), one_call=fast, fast_step=capi)
        li = LiveEstimator(CycleAssembler(jm, db, decode="compiled" if fast else "cantools", fast=fast), est)
        t0 = time.process_time()
        for msg in frames:
            li.on_message_received(msg)
        best = min(best, time.process_time() - t0)
    assert li is not None
    return best / max(1, li.counters.estimates) * 1e6, li


def sample_call_us(robot: Any, observers: Any, n_calls: int = 20000, rounds: int = 3) -> dict[str, float]:
    """CPU µs of one sample from Python on the one-C-call path (terms + every observer), best of ``rounds``
    interleaved rounds, each path on a fresh estimator:

    - ``capi``: ``StreamingEstimator.step(t, q, qd, tau)`` through the CPython-API step (``fto_fmi._fto_step``:
      q, q̇, τ read in place, estimates copied out as a dict) — the path every caller takes now;
    - ``ctypes``: the same through ctypes (``fast_step=False``: three row copies into the fixed input buffer,
      the ctypes call, the estimates copied out) — the path before;
    - ``capi_bare`` / ``ctypes_bare``: the bare calls (``SampleStep.fast(t, q, qd, tau)``, ``SampleStep.step(t)``
      on the fixed buffer), the floor of each."""
    n = robot.n
    rng = np.random.default_rng(0)
    q, qd, tau = (rng.normal(0, 0.3, n) for _ in range(3))
    new = StreamingEstimator(robot, observers())
    old = StreamingEstimator(robot, observers(), fast_step=False)
    assert new._one is not None and new._one.fast is not None, "the CPython-API step is not built"
    assert old._one is not None and old._one.fast is None
    fast, bare = new._one.fast, old._one.step
    calls = {"capi": (new, lambda k: new.step(k * PERIOD, q, qd, tau)),
             "ctypes": (old, lambda k: old.step(k * PERIOD, q, qd, tau)),
             "capi_bare": (new, lambda k: fast(k * PERIOD, q, qd, tau)),
             "ctypes_bare": (old, lambda k: bare(k * PERIOD))}
    best = dict.fromkeys(calls, np.inf)
    for _ in range(rounds):
        for name, (est, call) in calls.items():
            est.reset()
            t0 = time.process_time()
            for k in range(n_calls):
                call(k)
            best[name] = min(best[name], time.process_time() - t0)
    return {name: b / n_calls * 1e6 for name, b in best.items()}


def estimate_frames_us(db: Any, n: int, n_calls: int = 4000, rounds: int = 3) -> dict[str, object]:
    """CPU µs of one cycle's estimate frames for ``n`` joints: ``cantools`` (``protocol.estimate_frames``) and
    ``fast`` (``GroupedEncoder``), best of ``rounds`` interleaved rounds; ``same``: equal frames on every call."""
    from fto_fmi.live.fast_frames import GroupedEncoder
    from fto_fmi.live.protocol import ESTIMATE_MESSAGES, estimate_frames

    rows = np.random.default_rng(2).normal(0, 5.0, (n_calls, n))
    encoder = GroupedEncoder(db, ESTIMATE_MESSAGES, "tau_ext", n)
    calls = {"cantools": lambda k: estimate_frames(db, k * PERIOD, rows[k]),
             "fast": lambda k: encoder.frames(k * PERIOD, rows[k])}
    best = dict.fromkeys(calls, np.inf)
    for _ in range(rounds):
        for name, call in calls.items():
            t0 = time.process_time()
            for k in range(n_calls):
                call(k)
            best[name] = min(best[name], time.process_time() - t0)
    same = all([(m.arbitration_id, bytes(m.data), m.timestamp, m.dlc) for m in calls["fast"](k)]
               == [(m.arbitration_id, bytes(m.data), m.timestamp, m.dlc) for m in calls["cantools"](k)]
               for k in range(0, n_calls, 7))
    return {"cantools_us": round(best["cantools"] / n_calls * 1e6, 2),
            "fast_us": round(best["fast"] / n_calls * 1e6, 2),
            "ratio": round(best["cantools"] / best["fast"], 2), "same_frames": same}


def recorder_us(n: int, n_cycles: int = 4000, rounds: int = 3) -> dict[str, object]:
    """Process CPU µs per cycle of ``McapRecorder`` for ``n`` joints and one observer, cycles handed to the
    writer one by one (``one_by_one``) and in batches (``batched``), best of ``rounds`` interleaved rounds
    (``write_cycle`` calls and ``close``, the writer thread included); ``same_file``: identical bytes."""
    import tempfile

    from fto_fmi.live.recorder import HAND_OVER, McapRecorder

    rows = np.random.default_rng(3).normal(0, 1.0, (n_cycles, 5, n))
    names = tuple(f"joint{k + 1}" for k in range(n))
    ways = {"one_by_one": 1, "batched": HAND_OVER}
    best = dict.fromkeys(ways, np.inf)
    data: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            for name, hand_over in ways.items():
                path = Path(tmp) / f"{name}.mcap"
                t0 = time.process_time()
                rec = McapRecorder(path, names, ["FTO"], hand_over=hand_over)
                for k in range(n_cycles):
                    q, qd, tau, ref, est = rows[k]
                    rec.write_cycle(k * PERIOD, q, qd, tau, ref, {"FTO": est})
                rec.close()
                best[name] = min(best[name], time.process_time() - t0)
                data[name] = path.read_bytes()
    return {"one_by_one_us": round(best["one_by_one"] / n_cycles * 1e6, 2),
            "batched_us": round(best["batched"] / n_cycles * 1e6, 2),
            "ratio": round(best["one_by_one"] / best["batched"], 2),
            "same_file": data["one_by_one"] == data["batched"]}


def same_estimates(robot: Any, observers: Any, n_samples: int = 2000) -> bool:
    """Whether the CPython-API and the ctypes step give bit-identical estimates on the same random samples."""
    rng = np.random.default_rng(1)
    new = StreamingEstimator(robot, observers())
    old = StreamingEstimator(robot, observers(), fast_step=False)
    for k in range(n_samples):
        q, qd, tau = rng.normal(0, 0.5, (3, robot.n))
        a, b = new.step(k * PERIOD, q, qd, tau), old.step(k * PERIOD, q, qd, tau)
        if not all(np.array_equal(a[name], b[name]) for name in a):
            return False
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per robot, default 4")
    parser.add_argument("--repeat", type=int, default=3, help="runs per path (best counts), default 3")
    parser.add_argument("--robots", default="planar2,panda", help="comma-separated: planar2, panda")
    args = parser.parse_args()
    db = load_dbc()
    results: dict[str, dict[str, object]] = {}
    for name in [r.strip() for r in args.robots.split(",") if r.strip()]:
        robot, jm, observers, frames = _setup(name, args.seconds, db)
        load_before = os.getloadavg()[0]
        fast_us, fast_li = per_cycle_us(robot, jm, observers, frames, db, True, args.repeat)
        ct_us, ct_li = per_cycle_us(robot, jm, observers, frames, db, True, args.repeat, capi=False)
        slow_us, slow_li = per_cycle_us(robot, jm, observers, frames, db, False, args.repeat)
        same = all(fast_li.counters.estimates == li.counters.estimates and all(
            np.array_equal(fast_li.last[k], li.last[k]) for k in fast_li.last) for li in (ct_li, slow_li))
        calls = sample_call_us(robot, observers)
        send = estimate_frames_us(db, robot.n)
        record = recorder_us(robot.n)
        cycles = fast_li.counters.estimates
        res = {"cycles": cycles, "frames_per_cycle": round(len(frames) / cycles, 2),
               "fast_us_per_cycle": round(fast_us, 1), "fast_ctypes_us_per_cycle": round(ct_us, 1),
               "generic_us_per_cycle": round(slow_us, 1), "ratio": round(slow_us / fast_us, 2),
               "one_sample_c_call_us": round(calls["capi"], 2),
               "one_sample_ctypes_call_us": round(calls["ctypes"], 2),
               "sample_call_ratio": round(calls["ctypes"] / calls["capi"], 2),
               "bare_c_call_us": round(calls["capi_bare"], 2), "bare_ctypes_call_us": round(calls["ctypes_bare"], 2),
               "estimate_frames_us_cantools": send["cantools_us"], "estimate_frames_us_fast": send["fast_us"],
               "estimate_frames_ratio": send["ratio"], "estimate_frames_same": send["same_frames"],
               "record_us_per_cycle_one_by_one": record["one_by_one_us"],
               "record_us_per_cycle_batched": record["batched_us"], "record_ratio": record["ratio"],
               "record_same_file": record["same_file"],
               "same_last_estimate": same, "capi_equals_ctypes": same_estimates(robot, observers),
               "load_avg_1min": round((load_before + os.getloadavg()[0]) / 2, 2)}
        results[name] = res
        print(f"{name}: fast {fast_us:.1f} µs/cycle (with the ctypes step {ct_us:.1f}), generic {slow_us:.1f} "
              f"µs/cycle (ratio {slow_us / fast_us:.2f}); one sample from Python: CPython-API step "
              f"{calls['capi']:.2f} µs, ctypes {calls['ctypes']:.2f} µs (ratio {res['sample_call_ratio']}; bare "
              f"calls {calls['capi_bare']:.2f} / {calls['ctypes_bare']:.2f} µs); bit-identical "
              f"{res['capi_equals_ctypes']}; estimate frames to send: cantools {send['cantools_us']} µs, fast "
              f"{send['fast_us']} µs a cycle (ratio {send['ratio']}, same {send['same_frames']}); recorder: cycles "
              f"handed over one by one {record['one_by_one_us']} µs, in batches {record['batched_us']} µs a cycle "
              f"(ratio {record['ratio']}, same file {record['same_file']}); "
              f"load {res['load_avg_1min']}", flush=True)
    panda = results.get("panda")
    goal = None if panda is None else bool(panda["fast_us_per_cycle"] <= GOAL_PANDA_US  # type: ignore[operator]
                                           and panda["one_sample_c_call_us"] <= GOAL_SAMPLE_US)  # type: ignore[operator]
    print(json.dumps({"bench": "listener_cpu", "goal_panda_us_per_cycle": GOAL_PANDA_US,
                      "goal_sample_call_us": GOAL_SAMPLE_US, "robots": results, "goal_met": goal}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
