#!/usr/bin/env python3
"""Write the shipped sample logs (deterministic) or a long synthetic MCAP for benchmarks.

Default: from the simulated arm's ``paper`` and ``collision`` scenarios (noise seed 0) write, into ``--dir``
(default ``logs/``): ``<scenario>.mcap`` (ROS 2 JointState on /joint_states, ground truth τ_d as the effort
of a JointState on /ground_truth/tau_ext, the scenario as an MCAP metadata record), the same run as a
candump ``<scenario>.log`` (the arm's CAN frames: truth first, then one MIT-mode feedback frame per joint,
so quantised as a real actuator reports it) and as ``<scenario>.csv``; plus copies of the DBC and joint map
the candump logs need (``arm.dbc``, ``arm_joint_map.toml``). Absolute time starts at ``--t0`` (Unix s).

``--only NAMES``: write only these of the files (comma-separated, e.g. ``paper.mcap,collision.csv``); a
scenario is simulated only when one of its files is asked for.

``--samples N --out FILE``: one 2-DOF MCAP of N samples at 1 ms (the paper motion forth and back, repeated,
time continuous) for the ``analyze`` benchmark; write it to /tmp, it is not shipped.

Examples::

    python tools/make_sample_logs.py                      # refresh logs/
    python tools/make_sample_logs.py --only paper.csv     # refresh one file
    python tools/make_sample_logs.py --samples 1000000 --out /tmp/long.mcap
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np

from fto_fmi.live.protocol import feedback_frames, load_dbc, truth_frames
from fto_fmi.logs import McapWriter, seconds_to_ns, write_can_log, write_table
from fto_fmi.sim import SimRun, collision_scenario, paper_scenario
from fto_fmi.sim.scenarios import Scenario

ROOT = Path(__file__).resolve().parents[1]
#: 2026-01-01T00:00:00Z: absolute start of every shipped log, s
T0 = 1_767_225_600
SEED = 0
#: Scenario name → factory; other robots' logs append here.
SCENARIOS: dict[str, Callable[[], Scenario]] = {"paper": paper_scenario, "collision": collision_scenario}
#: The files of each scenario run, by suffix.
SCENARIO_SUFFIXES = (".mcap", ".log", ".csv")
PROTOCOL_FILES = ("arm.dbc", "arm_joint_map.toml")
URDF_ROBOT_FILES = ("panda_collision.mcap",)


def file_names() -> list[str]:
    """Every file the default run can write, in writing order (the URDF robot's only with the urdf extra)."""
    return [*PROTOCOL_FILES, *(f"{name}{suffix}" for name in SCENARIOS for suffix in SCENARIO_SUFFIXES),
            *URDF_ROBOT_FILES]


def can_frames(run: SimRun, t0: float) -> Iterator[object]:
    """The arm's frames of every sample: ground truth, then one feedback frame per joint, at t0 + t."""
    db = load_dbc()
    s = run.samples
    assert s.tau_ext_ref is not None
    for k in range(len(s)):
        t = t0 + float(s.t[k])
        yield from truth_frames(db, t, s.tau_ext_ref[k])
        yield from feedback_frames(db, t, s.q[k], s.qd[k], s.tau[k])


def write_scenario_logs(scenario: Scenario, out: Path, t0: int = T0, seed: int = SEED,
                        suffixes: Sequence[str] = SCENARIO_SUFFIXES) -> list[Path]:
    """``<name>.mcap``, ``<name>.log`` and ``<name>.csv`` of one scenario run (those of ``suffixes``);
    returns the paths."""
    if not suffixes:
        return []
    run = scenario.run(seed=seed)
    s = run.samples
    paths = []
    if ".mcap" in suffixes:
        mcap_path = out / f"{scenario.name}.mcap"
        with McapWriter(mcap_path) as w:
            w.add_metadata("scenario", {"name": scenario.name, "seed": str(seed),
                                        "parameters": json.dumps(scenario.to_dict(), sort_keys=True)})
            w.write_samples(s, t0_ns=t0 * 1_000_000_000)
        paths.append(mcap_path)
    if ".log" in suffixes:
        log_path = out / f"{scenario.name}.log"
        write_can_log(can_frames(run, float(t0)), log_path, channel="can0")
        paths.append(log_path)
    if ".csv" in suffixes:
        paths.append(write_table(s, out / f"{scenario.name}.csv"))
    return paths


def copy_protocol(out: Path, names: Sequence[str] = PROTOCOL_FILES) -> list[Path]:
    """Copies of the packaged DBC and joint map beside the candump logs (those of ``names``)."""
    paths = []
    for name in names:
        src = Path(str(resources.files("fto_fmi").joinpath("data", name)))
        dst = out / name
        shutil.copyfile(src, dst)
        paths.append(dst)
    return paths


def write_long_mcap(path: Path, n_samples: int, t0: int = T0, seed: int = SEED) -> int:
    """N samples of the paper motion forth (q_s → q_e) and back, repeated with continuous time."""
    forth = paper_scenario()
    back = replace(forth, name="paper-back", q_start=forth.q_end, q_end=forth.q_start)
    runs = [sc.run(seed=seed).samples for sc in (forth, back)]
    block = len(runs[0]) - 1               # drop each run's last sample: the next one starts there
    dt = forth.dt
    written = 0
    with McapWriter(path, chunk_size=4 << 20) as w:
        k = 0
        while written < n_samples:
            s = runs[k % 2]
            m = min(block, n_samples - written)
            t = (written + np.arange(m)) * dt
            t_ns = seconds_to_ns(t, t0 * 1_000_000_000)
            w.write_joint_states("/joint_states", t_ns, s.joint_names, s.q[:m], s.qd[:m], s.tau[:m])
            assert s.tau_ext_ref is not None
            w.write_joint_states("/ground_truth/tau_ext", t_ns, s.joint_names, np.zeros((m, 0)), None,
                                 s.tau_ext_ref[:m])
            written += m
            k += 1
    return written


# ---------------------------------------------------------------- 7-DOF Panda (URDF robot, issue 6)
def write_urdf_robot_logs(out: Path, t0: int = T0) -> list[Path]:
    """``panda_collision.mcap`` (tools/make_panda_log.py); skipped without the urdf extra (pinocchio)."""
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        print("skipping panda_collision.mcap: needs the urdf extra (pip install 'fto-fmi[urdf]')")
        return []
    from make_panda_log import write_panda_log  # tools/ is on sys.path when run as a script

    return write_panda_log(out / "panda_collision.mcap", seed=SEED, t0_ns=t0 * 1_000_000_000)
# ---------------------------------------------------------------- end of the Panda part


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dir", type=Path, default=ROOT / "logs", help="output directory (default logs/)")
    parser.add_argument("--samples", type=int, help="write one long MCAP of this many samples instead")
    parser.add_argument("--out", type=Path, help="file for --samples (e.g. /tmp/long.mcap)")
    parser.add_argument("--only", metavar="NAMES",
                        help="write only these files, comma-separated (e.g. paper.mcap,collision.csv)")
    parser.add_argument("--t0", type=int, default=T0, help="absolute start time, Unix s (default %(default)s)")
    args = parser.parse_args(argv)
    if args.samples is not None:
        if args.out is None or args.samples < 2:
            parser.error("--samples N (N >= 2) needs --out FILE")
        n = write_long_mcap(args.out, args.samples, args.t0)
        print(f"wrote {args.out} ({n} samples, {args.out.stat().st_size / 1e6:.1f} MB)")
        return 0
    wanted = file_names()
    if args.only is not None:
        asked = [name.strip() for name in args.only.split(",") if name.strip()]
        unknown = sorted(set(asked) - set(wanted))
        if unknown or not asked:
            parser.error(f"--only: unknown file(s) {', '.join(unknown) or '(none given)'}; the files are "
                         f"{', '.join(wanted)}")
        wanted = [name for name in wanted if name in asked]
    args.dir.mkdir(parents=True, exist_ok=True)
    paths = copy_protocol(args.dir, [name for name in PROTOCOL_FILES if name in wanted])
    for name, factory in SCENARIOS.items():
        paths += write_scenario_logs(factory(), args.dir, args.t0,
                                     suffixes=[sx for sx in SCENARIO_SUFFIXES if f"{name}{sx}" in wanted])
    if any(name in wanted for name in URDF_ROBOT_FILES):
        paths += write_urdf_robot_logs(args.dir, args.t0)
    total = sum(p.stat().st_size for p in paths)
    for p in paths:
        print(f"{p}  {p.stat().st_size / 1e3:.0f} kB")
    print(f"total {total / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
