"""What the analysis benchmarks share: the generated sample log, and an earlier revision of the package to
time against.

- :func:`make_sample_log`: a ``samples``-sample 2-DOF MCAP by ``tools/make_sample_logs.py`` (the paper motion
  forth and back at 1 kHz, JointState + ground truth), not timed by the caller.
- :func:`given_or_made_log`: the ``--log`` a benchmark was given, else such a log made in its work folder.
- :func:`export_package`: ``fto_fmi`` at a git revision, unpacked under a folder (optionally renamed, to be
  imported beside this tree's), with this tree's compiled core copied in where it is to run.
- :func:`build_core_at`: that revision's own C observer core (its ``fmu/src/fto_*.c``), compiled with the
  flags setup.py uses, so a baseline is timed on the C of its time.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def make_sample_log(samples: int, path: Path) -> Path:
    """Write the ``samples``-sample sample MCAP to ``path``; returns ``path``."""
    subprocess.run([sys.executable, str(ROOT / "tools" / "make_sample_logs.py"), "--samples", str(samples),
                    "--out", str(path)], check=True, stdout=subprocess.DEVNULL)
    return path


def given_or_made_log(log: Path | None, samples: int, work: Path) -> Path:
    """``log`` if given, else a ``samples``-sample sample log made as ``work/long.mcap``."""
    return log if log is not None else make_sample_log(samples, work / "long.mcap")


def export_package(rev: str, dest: Path, name: str = "fto_fmi", with_core: bool = False) -> Path:
    """The package ``fto_fmi`` at git revision ``rev`` as ``dest/name``; ``with_core``: this tree's compiled
    observer core copied into it (a revision's sources alone have none). Returns ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "fto_fmi"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    if name != "fto_fmi":
        (dest / "fto_fmi").rename(dest / name)
    if with_core:
        for lib in (ROOT / "fto_fmi").glob("_fto_core*"):
            shutil.copy2(lib, dest / name / lib.name)
    return dest


#: setup.py's compiler flags for the core (a baseline's core is built with them too)
CORE_FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math"]


def build_core_at(rev: str, lib: Path, work: Path) -> Path:
    """Compile the C observer core of git revision ``rev`` (its ``fmu/src/fto_*.c``, unpacked under ``work``)
    with Python's CFLAGS and :data:`CORE_FLAGS` into the shared library ``lib``; returns ``lib``."""
    src = work / "baseline_src"
    src.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "fmu/src"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    cflags = (sysconfig.get_config_var("CFLAGS") or "").split()
    subprocess.run([sysconfig.get_config_var("CC").split()[0], *cflags, "-fPIC", *CORE_FLAGS, "-shared",
                    "-I", str(src / "fmu" / "src"), *map(str, sorted((src / "fmu" / "src").glob("fto_*.c"))),
                    "-o", str(lib), "-lm"], check=True)
    return lib


def ratio(old: float, new: float) -> float | None:
    """``old / new`` to 3 decimals, None where ``new`` is 0 (a CPU time below the clock's tick on a tiny log)."""
    return round(old / new, 3) if new > 0 else None


def print_load_and_json(result: dict[str, object], load_before: tuple[float, float, float]) -> None:
    """Add the CPU count and the 1-minute load average before and now to ``result``, print the load line and
    then ``result`` as the benchmark's last line (one JSON object)."""
    load = os.getloadavg()
    result |= {"cpus": os.cpu_count(), "load_1min_before": round(load_before[0], 2), "load_1min": round(load[0], 2)}
    print(f"load average (1 min) {load_before[0]:.2f} before, {load[0]:.2f} after, on {os.cpu_count()} CPUs")
    print(json.dumps(result))
