"""``fto-fmi reproduce``: the paper's 2-link study (Table 1, Figures 3–4) over N noise seeds."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..atomic import write_text_atomic
from ..observers import PAPER_OBSERVERS, canonical_name
from ..plots_paper import paper_figures
from ..sim.scenarios import get_scenario
from ..study import format_table, run_study
from ._common import output_dir


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``reproduce``."""
    p = sub.add_parser("reproduce", help="reproduce the paper's Table 1 and Figures 3-4",
                       description=__doc__)
    p.add_argument("--seeds", type=int, default=5, help="number of noise seeds (0 .. N-1), default 5")
    p.add_argument("--observers", default=",".join(PAPER_OBSERVERS),
                   help="comma-separated observers, default %(default)s (also FTO_reduced, FTO_basic, STA)")
    p.add_argument("--scenario", default="paper", help="scenario name, default %(default)s")
    p.add_argument("--backend", choices=("core", "reference"), default="core",
                   help="observer implementation: compiled core (default) or the NumPy reference")
    p.add_argument("--out", type=Path, default=Path("out/reproduce"),
                   help="output folder (default: out/reproduce in the current folder)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the study, print the table, write table.json, table.md and the two figures."""
    from ..errors import ParameterError

    if args.seeds < 1:
        raise ParameterError(f"--seeds must be >= 1, got {args.seeds}")
    names = [canonical_name(s) for s in args.observers.split(",") if s.strip()]
    if not names:
        raise ParameterError(f"--observers {args.observers!r}: name at least one observer, e.g. FTO,GMO")
    scenario = get_scenario(args.scenario)
    out: Path = output_dir(args.out)  # checked before minutes of simulation, not after
    import sys

    from tqdm import tqdm

    with tqdm(total=args.seeds, desc="seeds", unit="seed", disable=not sys.stderr.isatty()) as bar:
        study = run_study(scenario, range(args.seeds), names, backend=args.backend,
                          time_core=args.backend == "core", progress=bar.update)
    table = format_table(study)
    write_text_atomic(out / "table.json", json.dumps(study.to_dict(), indent=2) + "\n")
    write_text_atomic(out / "table.md", f"# Table 1 — scenario `{scenario.name}`, {args.seeds} seed(s)\n\n"
                      + table)
    run0 = study.first_run
    fig3, fig4 = paper_figures(run0.samples.t, run0.tau_d, study.first_estimates, out)
    print(table, end="")
    print(f"\nwrote {out / 'table.json'}, {out / 'table.md'}, {fig3}, {fig4}")
    return 0
