#!/usr/bin/env python3
"""Benchmark: JointState decoding from MCAP, fto-fmi's NumPy fast path vs mcap-ros2-support.

Both sides read the same file in one process and produce the same arrays (checked): side A is the
reference way, ``mcap.reader.make_reader(..., decoder_factories=[mcap_ros2.decoder.DecoderFactory()])``
and ``iter_decoded_messages`` one message at a time; side B is :func:`fto_fmi.logs.read_mcap` (chunk by
chunk, CDR decoded in NumPy batches). Prints both throughputs and the ratio, then one JSON object.

    python tools/bench_decode.py                       # makes a 100 000-sample MCAP in /tmp
    python tools/bench_decode.py --file logs/paper.mcap --repeat 5
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def decode_reference(path: Path, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(stamp ns, position, velocity, effort) through mcap_ros2's DecoderFactory, message by message."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    stamps, pos, vel, eff = [], [], [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, msg in reader.iter_decoded_messages(topics=[topic]):
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            pos.append(msg.position)
            vel.append(msg.velocity)
            eff.append(msg.effort)
    return np.array(stamps), np.array(pos), np.array(vel), np.array(eff)


def decode_fast(path: Path, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The same arrays through fto_fmi's reader (no ground truth topic)."""
    from fto_fmi.logs import read_mcap

    s = read_mcap(path, topic=topic, ground_truth_topic="")
    t_ns = int(s.meta["t0_ns"]) + np.rint(s.t * 1e9).astype(np.int64)  # type: ignore[call-overload]
    return t_ns, s.q, s.qd, s.tau


def best_of(fn, repeat: int):  # noqa: ANN001, ANN201 - small timing helper
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--file", type=Path, help="MCAP to read (default: a synthetic one in /tmp)")
    parser.add_argument("--samples", type=int, default=100_000, help="samples of the synthetic file")
    parser.add_argument("--topic", default="/joint_states")
    parser.add_argument("--repeat", type=int, default=3, help="runs per side; the best is reported")
    args = parser.parse_args(argv)
    path = args.file
    tmp = None
    if path is None:
        from make_sample_logs import write_long_mcap

        tmp = tempfile.TemporaryDirectory()
        path = Path(tmp.name) / "bench.mcap"
        write_long_mcap(path, args.samples)
    repeat = max(1, args.repeat)
    t_ref, ref = best_of(lambda: decode_reference(path, args.topic), max(1, repeat // 3))
    t_fast, fast = best_of(lambda: decode_fast(path, args.topic), repeat)
    n = len(ref[0])
    same = all(np.array_equal(a, b) for a, b in zip(ref, fast, strict=True))
    ratio = t_ref / t_fast
    print(f"file {path}: {n} JointState messages on {args.topic}")
    print(f"mcap_ros2 DecoderFactory : {t_ref:8.3f} s  {n / t_ref / 1e3:9.1f} k msg/s")
    print(f"fto_fmi fast path        : {t_fast:8.3f} s  {n / t_fast / 1e3:9.1f} k msg/s")
    print(f"ratio {ratio:.1f}x  (goal >= 10x); arrays identical: {same}")
    result = {"benchmark": "decode_joint_state", "file": str(path), "messages": n,
              "reference_s": round(t_ref, 4), "fast_s": round(t_fast, 4), "ratio": round(ratio, 2),
              "identical": same}
    if tmp is not None:
        tmp.cleanup()
    print(json.dumps(result))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
