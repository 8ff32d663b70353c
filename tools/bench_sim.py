#!/usr/bin/env python3
"""Benchmark the 2-link simulator on the C plant against the Python plant, on the same run.

Figures (wall time on this machine, side by side in one process):

- the paper run (4001 samples, noise seed 0): ``Scenario.run`` (C plant, best of ``--repeat``) and
  ``Scenario.run_python`` (the Python plant, the test oracle; once), their ratio and the largest difference
  of the two records (they draw the same noise);
- the stepping plant ``sim-arm`` uses: µs per cycle of ``CPlant.advance`` (best of ``--repeat`` × 4000);
- ``fto-fmi reproduce --seeds N`` (default 100) as a user runs it (a subprocess: interpreter start, study,
  table, figures): wall and CPU time (the process and its children), with the load average beside them;
  twice, alternating: as it runs (Figures 3-4 drawn in a forked child while the seeds simulate) and with the
  figures drawn after the study in the one process (forking switched off: the path before), and the Table 1
  RMSE of the two runs compared (they must be equal).

Goals of issue 14: paper run ≤ 20 ms, ``reproduce --seeds 100`` ≤ 10 s. The last line is one JSON object.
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
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from fto_fmi.sim import paper_scenario  # noqa: E402
from fto_fmi.sim.c_plant import CPlant  # noqa: E402


def best_of(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    """Best wall time of ``fn()`` over ``repeat`` calls, s."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5, help="repeats of the C timings (best of), default 5")
    parser.add_argument("--seeds", type=int, default=100, help="seeds of the reproduce run, default 100")
    parser.add_argument("--no-reproduce", action="store_true", help="skip the reproduce run")
    args = parser.parse_args(argv)

    sc = paper_scenario()
    sc.run(0)  # load the library once
    c_s = best_of(lambda: sc.run(0), args.repeat)
    t0 = time.perf_counter()
    py = sc.run_python(0)
    py_s = time.perf_counter() - t0
    c = sc.run(0)
    diff = max(float(np.abs(getattr(c, k) - getattr(py, k)).max()) for k in ("q", "qd", "tau", "tau_d"))
    print(f"paper run, {len(c.samples)} samples: C plant {c_s * 1e3:.2f} ms, Python plant {py_s * 1e3:.0f} ms, "
          f"ratio {py_s / c_s:.0f}x; largest difference of the records {diff:.2e}")

    def steps() -> None:
        plant = CPlant(sc, 0)
        for _ in range(4000):
            plant.advance()

    step_us = best_of(steps, args.repeat) / 4000 * 1e6
    print(f"stepping plant (sim-arm): {step_us:.1f} µs per cycle (C step + ctypes + numpy noise rows)")

    rep: dict[str, object] = {}
    if not args.no_reproduce:
        load0 = os.getloadavg()[0]
        runs = {side: [reproduce(args.seeds, side == "sequential")] for side in ("forked", "sequential")}
        load1 = os.getloadavg()[0]
        tables = {side: r[0][2] for side, r in runs.items()}
        same = tables["forked"] == tables["sequential"]
        for side, r in runs.items():
            wall, cpu, _ = r[0]
            print(f"fto-fmi reproduce --seeds {args.seeds}, figures {side}: {wall:.2f} s wall, {cpu:.2f} s CPU")
            rep[f"reproduce_{side}_s"] = round(wall, 2)
            rep[f"reproduce_{side}_cpu_s"] = round(cpu, 2)
        print(f"load {load0:.2f} → {load1:.2f}; Table 1 RMSE of the two runs equal: {same}")
        rep.update({"reproduce_load": [round(load0, 2), round(load1, 2)], "reproduce_tables_equal": same})
        if not same:
            return 1
    print(json.dumps({"paper_run_c_ms": round(c_s * 1e3, 3), "paper_run_python_ms": round(py_s * 1e3, 1),
                      "ratio": round(py_s / c_s, 1), "max_record_difference": diff,
                      "step_us_per_cycle": round(step_us, 2), "reproduce_seeds": args.seeds, **rep}))
    return 0


#: ``fto-fmi reproduce`` as before the forked figures: forking switched off, so the figures are drawn after the
#: study in the one process
SEQUENTIAL = ("import sys\nfrom fto_fmi import forked_call\nforked_call.can_fork = lambda: False\n"
              "from fto_fmi.cli import main\nsys.exit(main())\n")
CURRENT = "import sys\nfrom fto_fmi.cli import main\nsys.exit(main())\n"


def reproduce(seeds: int, sequential: bool) -> tuple[float, float, object]:
    """(wall s, CPU s of the process and its children, Table 1 RMSE per observer) of one reproduce run."""
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", SEQUENTIAL if sequential else CURRENT, "reproduce", "--seeds",
                               str(seeds), "--out", tmp, "--quiet"], capture_output=True, text=True, timeout=1800)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise SystemExit(proc.stdout + proc.stderr)
        table = json.loads((Path(tmp) / "table.json").read_text())
        if not all((Path(tmp) / f).stat().st_size > 0 for f in ("fig3_estimates.png", "fig4_errors.png")):
            raise SystemExit("reproduce wrote no figures")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, {r["observer"]: r["rmse_per_seed"] for r in table["rows"]}


if __name__ == "__main__":
    raise SystemExit(main())
