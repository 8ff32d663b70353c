#!/usr/bin/env python3
"""Write the robot presets' C tables into the package (``fto_fmi/data/robot_tables_<preset>.json``) from their
URDFs through pinocchio (the ``urdf`` extra), so the presets' C plants start without pinocchio.

``--check``: write nothing; exit 1 (naming the files) when a shipped file differs from what the URDF gives.
Run it after example-robot-data or :func:`fto_fmi.robots.urdf.robot_tables` changes; the test suite checks the
shipped files against the URDFs too.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fto_fmi.robots.shipped import SHIPPED_PRESETS, tables_file_name, urdf_tables  # noqa: E402

DATA = ROOT / "fto_fmi" / "data"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 when a file differs")
    parser.add_argument("--out", type=Path, default=DATA, help="folder of the files, default the package's data")
    args = parser.parse_args(argv)
    stale = []
    for preset in SHIPPED_PRESETS:
        path = args.out / tables_file_name(preset)
        text = urdf_tables(preset).to_json() + "\n"
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(str(path))
            continue
        path.write_text(text, encoding="utf-8")
        print(path)
    if stale:
        print(f"differ from the URDFs (run tools/gen_robot_tables.py): {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
