#!/usr/bin/env python3
"""Benchmark the Panda ``fto-fmi sim-arm`` start: time to its first frame, the old path (the robot loaded from
its URDF through pinocchio) against the new one (the preset's shipped C tables), in one run.

Each side runs ``fto-fmi sim-arm --scenario panda_collision --interface virtual --duration 0.05 --json`` as a
subprocess ``--repeat`` times, the sides alternating; the old side is the same command with the scenario's
shipped tables switched off (``tables=None``: ``NLinkScenario`` then builds the robot from the URDF as before).
Two figures per side (medians), wall time on this machine with the load average beside them:

- ``first_frame_s``: what the command reports, from the entry of its ``run`` (arguments parsed, modules of the
  command imported) to its first frame on the bus;
- ``spawn_to_first_frame_s``: from just before the subprocess is started to the first frame (interpreter start
  and imports included; both clocks are the system's monotonic clock).

Goal of issue 14: first frame ≤ 0.2 s after start. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence

COMMAND = ["sim-arm", "--scenario", "panda_collision", "--interface", "virtual", "--duration", "0.05", "--json"]
#: the old path: the scenario without its shipped tables, so its C plant gets them from the URDF via pinocchio
OLD = ("import dataclasses, sys\n"
       "from fto_fmi.sim import nlink\n"
       "make = nlink.NLINK_SCENARIOS['panda_collision']\n"
       "nlink.NLINK_SCENARIOS['panda_collision'] = lambda: dataclasses.replace(make(), tables=None)\n"
       "from fto_fmi.cli import main\n"
       "sys.exit(main(sys.argv[1:]))\n")
NEW = "import sys\nfrom fto_fmi.cli import main\nsys.exit(main(sys.argv[1:]))\n"


def run_once(code: str) -> tuple[float, float]:
    """(first_frame_s as the command reports it, spawn → first frame s) of one sim-arm run."""
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code, *COMMAND], capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise SystemExit(f"sim-arm failed ({proc.returncode}): {proc.stderr.strip()}")
    out = json.loads(proc.stdout)
    # first_frame_at: the child's monotonic clock reading at its first frame (the same clock as t0)
    return float(out["first_frame_s"]), float(out["first_frame_at"]) - t0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3, help="runs per side (alternating), default 3")
    args = parser.parse_args(argv)
    sides: dict[str, list[tuple[float, float]]] = {"urdf": [], "tables": []}
    load0 = os.getloadavg()[0]
    for _ in range(args.repeat):
        sides["urdf"].append(run_once(OLD))
        sides["tables"].append(run_once(NEW))
    load1 = os.getloadavg()[0]
    result: dict[str, object] = {"repeat": args.repeat, "load_before": round(load0, 2), "load_after": round(load1, 2)}
    for name, runs in sides.items():
        first = statistics.median(r[0] for r in runs)
        spawn = statistics.median(r[1] for r in runs)
        print(f"{name:6s}: first frame {first * 1e3:6.1f} ms after the command's start, {spawn * 1e3:6.1f} ms after "
              f"spawn (medians of {args.repeat}; runs {', '.join(f'{r[0] * 1e3:.0f}' for r in runs)} ms)")
        result[f"{name}_first_frame_s"] = round(first, 4)
        result[f"{name}_spawn_to_first_frame_s"] = round(spawn, 4)
    ratio = float(result["urdf_first_frame_s"]) / float(result["tables_first_frame_s"])  # type: ignore[arg-type]
    result["ratio"] = round(ratio, 2)
    print(f"ratio (urdf / tables, first frame after start): {ratio:.1f}x; load {load0:.2f} → {load1:.2f}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
