"""Write the 7-DOF Panda sample log: ``logs/panda_collision.mcap`` (ROS 2 MCAP, a few hundred kB).

The ``panda_collision`` scenario of :mod:`fto_fmi.sim.nlink` (computed-torque motion, collisions on
``panda_link5`` at 1.2 s and ``panda_link3`` at 2.3 s, 3 s at 1 kHz) through the project's MCAP writer:
``/joint_states`` (the 7 arm joints; rad, rad/s, N·m), ``/ground_truth/tau_ext`` (τ_d, N·m),
``/robot_description`` (the whole Panda URDF from example-robot-data, fingers included) and the scenario
as a metadata record. ``--effort current`` records the effort as motor current (UR style) instead, and
writes the parameter file (``<out>.params.toml``) that converts it back.

    .venv/bin/python tools/make_panda_log.py [--out logs/panda_collision.mcap] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from fto_fmi.atomic import write_text_atomic
from fto_fmi.logs.mcap_io import ROBOT_DESCRIPTION_TOPIC, McapWriter
from fto_fmi.robots.presets import preset_path
from fto_fmi.sim.nlink import panda_collision_scenario

#: Motor data for the current-effort variant: torque constant (N·m/A) and gear ratio per joint.
PANDA_MOTORS = {"torque_constant": 0.11, "gear_ratio": 100.0}


def write_panda_log(path: Path, *, seed: int = 0, effort: str = "torque", t0_ns: int = 0) -> list[Path]:
    """The Panda scenario run as an MCAP at ``path`` (plus its parameter file for ``effort="current"``);
    ``t0_ns`` is the absolute time of t = 0 (ns). Returns the paths written."""
    scenario = panda_collision_scenario()
    run = scenario.run(seed=seed)
    samples = run.samples
    written = [path]
    if effort == "current":
        per_amp = PANDA_MOTORS["torque_constant"] * PANDA_MOTORS["gear_ratio"]
        samples = replace(samples, tau=samples.tau / per_amp)
        params = path.with_suffix(".params.toml")
        write_text_atomic(
            params,
            'effort = "current"\n\n[defaults]\n'
            f"torque_constant = {PANDA_MOTORS['torque_constant']}  # N·m/A\n"
            f"gear_ratio = {PANDA_MOTORS['gear_ratio']}\n",
        )
        written.append(params)
    urdf = preset_path("panda").read_text(encoding="utf-8")
    with McapWriter(path) as writer:
        writer.write_string(ROBOT_DESCRIPTION_TOPIC, t0_ns, urdf)
        writer.write_samples(samples, t0_ns=t0_ns)
        writer.add_metadata("scenario", {"name": scenario.name, "seed": str(seed), "effort": effort,
                                         "parameters": json.dumps(scenario.to_dict(), default=float)})
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).resolve().parents[1] / "logs" / "panda_collision.mcap")
    parser.add_argument("--seed", type=int, default=0, help="noise seed")
    parser.add_argument("--effort", choices=("torque", "current"), default="torque",
                        help="record effort as joint torque (N·m) or motor current (A)")
    parser.add_argument("--t0", type=int, default=1_767_225_600,
                        help="absolute start time, Unix s (default 2026-01-01T00:00Z, as make_sample_logs.py)")
    args = parser.parse_args()
    for path in write_panda_log(args.out, seed=args.seed, effort=args.effort, t0_ns=args.t0 * 1_000_000_000):
        print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
