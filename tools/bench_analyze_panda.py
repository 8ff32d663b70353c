"""Benchmark: end-to-end ``fto-fmi analyze`` (FTO) of a 10^6-sample 7-DOF Panda MCAP; goal <= 20 s, <= 1 GB.

1. Makes the log (not timed): smooth multi-sine motion of the Panda's 7 joints at 1 kHz, joint torque from
   pinocchio's inverse dynamics (``rneaInParallel``) minus collision pulses on random links (``τ_d = Jᵀ F``,
   50 ms half-sines every ~4 s) plus N(0, 0.1²) N·m noise, written with the project's :class:`McapWriter`
   (``/joint_states``, ``/ground_truth/tau_ext``, ``/robot_description``).
2. Runs ``fto-fmi analyze LOG --observer fto`` in a child process (the robot from the bag's URDF), once
   with every output and once with ``--no-plots --no-overlay``, and reports each run's wall time and
   peak RSS (``wait4``), each as a ratio to the goal.
3. In this process, times the stages separately (read the MCAP, robot terms, ``estimate()``) so the
   total can be attributed (the rest is detection and writing tables, overlay and plots).

The last line is one JSON object.

    .venv/bin/python tools/bench_analyze_panda.py --samples 1000000 [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from fto_fmi.logs.mcap_io import ROBOT_DESCRIPTION_TOPIC, McapWriter, read_mcap
from fto_fmi.observers import compute_terms
from fto_fmi.pipeline import CHUNK, build_observers, estimate
from fto_fmi.robots.presets import load_preset, preset_path
from fto_fmi.samples import JointSamples
from fto_fmi.sim.nlink import PANDA_READY

GOAL_S = 20.0
GOAL_BYTES = 1 << 30
LINKS = ("panda_link3", "panda_link4", "panda_link5", "panda_link6", "panda_link7")


def make_samples(n_samples: int, seed: int = 0) -> JointSamples:
    """The synthetic Panda record (see the module docstring), with τ_d as reference."""
    robot = load_preset("panda")
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) * 1e-3
    amp = rng.uniform(0.15, 0.4, (3, 7))
    freq = rng.uniform(0.05, 0.4, (3, 7))
    phase = rng.uniform(0, 2 * np.pi, (3, 7))
    w = 2 * np.pi * freq
    arg = w[None] * t[:, None, None] + phase[None]
    q = np.asarray(PANDA_READY) + (amp * np.sin(arg)).sum(axis=1)
    qd = (amp * w * np.cos(arg)).sum(axis=1)
    qdd = (-amp * w**2 * np.sin(arg)).sum(axis=1)
    del arg
    pool = pin.ModelPool(robot.model, 2)
    tau_id = np.empty((7, n_samples))
    pin.rneaInParallel(
        2, pool, np.asfortranarray(q.T), np.asfortranarray(qd.T), np.asfortranarray(qdd.T), tau_id
    )
    tau_d = np.zeros((n_samples, 7))
    width = 50
    for onset in range(1500, n_samples - width, 4000):
        link = LINKS[rng.integers(len(LINKS))]
        force = rng.normal(0, 25, 3)
        for k in range(onset, onset + width):
            tau_d[k] = robot.point_jacobian(q[k], link).T @ (np.sin(np.pi * (k - onset) / width) * force)
    tau = tau_id.T - tau_d + rng.normal(0, 0.1, (n_samples, 7))
    return JointSamples(t, q, qd, tau, robot.joint_names, tau_d, source="bench")


def write_log(samples: JointSamples, path: Path) -> None:
    """The record as a ROS 2 MCAP with the Panda's URDF on /robot_description."""
    with McapWriter(path) as writer:
        writer.write_string(ROBOT_DESCRIPTION_TOPIC, 0, preset_path("panda").read_text(encoding="utf-8"))
        writer.write_samples(samples)


def stages(path: Path) -> dict[str, float]:
    """Seconds in this process for reading the MCAP, the robot terms alone (chunked as in the pipeline) and
    ``estimate()`` (terms + observer core + metrics), each on a fresh robot model."""
    t0 = time.perf_counter()
    samples = read_mcap(path)
    t1 = time.perf_counter()
    robot = load_preset("panda")
    for start in range(0, len(samples), CHUNK):
        compute_terms(robot, samples.take(slice(start, start + CHUNK)), ("momentum",))
    t2 = time.perf_counter()
    estimate(samples, load_preset("panda"), build_observers(["FTO"], 7), backend="core")
    t3 = time.perf_counter()
    return {"read_s": t1 - t0, "terms_s": t2 - t1, "estimate_s": t3 - t2}


def run_analyze(log: Path, out: Path, extra: list[str]) -> tuple[float, int]:
    """``fto-fmi analyze LOG --observer fto`` in a child process: (wall time s, its peak RSS bytes)."""
    cmd = [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())",
           "analyze", str(log), "--observer", "fto", "--out", str(out), *extra]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise SystemExit(f"analyze {' '.join(extra)} failed with exit code {proc.returncode}: {err.strip()}")
    return wall, usage.ru_maxrss * 1024  # Linux reports kB


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1_000_000, help="samples in the log (default 10^6)")
    parser.add_argument("--keep", type=Path, default=None, help="write the log and outputs here (kept)")
    args = parser.parse_args(argv)
    if args.samples < 1000:
        parser.error("--samples must be >= 1000")
    variants = {"full": [], "no_plots_no_overlay": ["--no-plots", "--no-overlay"]}
    runs: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_panda_") as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        log = folder / "panda_bench.mcap"
        t0 = time.perf_counter()
        write_log(make_samples(args.samples), log)
        t_make = time.perf_counter() - t0
        for name, extra in variants.items():
            wall, peak = run_analyze(log, folder / f"out_{name}", extra)
            runs[name] = {"wall_s": round(wall, 3), "time_ratio_to_goal": round(wall / GOAL_S, 3),
                          "peak_rss_bytes": peak, "rss_ratio_to_goal": round(peak / GOAL_BYTES, 3)}
        split = stages(log)
        size = log.stat().st_size
    print(f"log: {args.samples} samples, {size / 1e6:.1f} MB (made in {t_make:.1f} s)")
    for name, r in runs.items():
        print(f"analyze --observer fto [{name}]: {r['wall_s']:.2f} s (goal {GOAL_S:.0f} s, ratio "
              f"{r['time_ratio_to_goal']:.2f}), peak RSS {r['peak_rss_bytes'] / 2**20:.0f} MiB "
              f"(goal 1024 MiB, ratio {r['rss_ratio_to_goal']:.2f})")
    print("stages in-process: " + ", ".join(f"{k} {v:.2f} s" for k, v in split.items()))
    print(json.dumps({"bench": "analyze_panda", "samples": args.samples, "log_bytes": size,
                      "runs": runs, **{k: round(v, 3) for k, v in split.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
