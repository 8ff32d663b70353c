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

import numpy as np

from fto_fmi.atomic import write_text_atomic
from fto_fmi.logs.mcap_io import ROBOT_DESCRIPTION_TOPIC, McapWriter
from fto_fmi.robots.presets import preset_path
from fto_fmi.sim.nlink import panda_collision_scenario

#: Motor data for the current-effort variant: torque constant (N·m/A) and gear ratio per joint.
PANDA_MOTORS = {"torque_constant": 0.11, "gear_ratio": 100.0}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parents[1] / "logs" / "panda_collision.mcap"
    )
    parser.add_argument("--seed", type=int, default=0, help="noise seed")
    parser.add_argument(
        "--effort",
        choices=("torque", "current"),
        default="torque",
        help="record effort as joint torque (N·m) or motor current (A)",
    )
    args = parser.parse_args()

    scenario = panda_collision_scenario()
    run = scenario.run(seed=args.seed)
    samples = run.samples
    if args.effort == "current":
        per_amp = PANDA_MOTORS["torque_constant"] * PANDA_MOTORS["gear_ratio"]
        samples = replace(samples, tau=samples.tau / per_amp)
        params = args.out.with_suffix(".params.toml")
        write_text_atomic(
            params,
            'effort = "current"\n\n[defaults]\n'
            f"torque_constant = {PANDA_MOTORS['torque_constant']}  # N·m/A\n"
            f"gear_ratio = {PANDA_MOTORS['gear_ratio']}\n",
        )
    urdf = preset_path("panda").read_text(encoding="utf-8")
    with McapWriter(args.out) as writer:
        writer.write_string(ROBOT_DESCRIPTION_TOPIC, 0, urdf)
        writer.write_samples(samples)
        writer.add_metadata(
            "scenario",
            {
                "json": json.dumps(scenario.to_dict(), default=float),
                "seed": str(args.seed),
                "effort": args.effort,
            },
        )
    size = args.out.stat().st_size
    peak = np.abs(run.tau_d).max(axis=0)
    print(
        f"wrote {args.out} ({size / 1e3:.0f} kB, {len(samples)} samples, peak |tau_d| per joint "
        f"{np.round(peak, 2).tolist()} N m)"
    )


if __name__ == "__main__":
    main()
