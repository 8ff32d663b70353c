"""``fto-fmi reproduce``: the paper's 2-link study (Table 1, Figures 3–4) over N noise seeds."""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from ..atomic import write_text_atomic
from ..forked_call import ForkedCall, start
from ..observers import DEFAULT_SCHEME, PAPER_OBSERVERS, SCHEMES, canonical_name
from ..plots_paper import FORMATS, paper_figures
from ..sim.scenarios import get_scenario
from ..study import format_table, run_study
from ._common import add_result_options, emit, output_dir, progress_bar

if TYPE_CHECKING:
    import numpy as np

    from ..sim.arm import SimRun


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``reproduce``."""
    p = sub.add_parser("reproduce", description=__doc__)
    p.add_argument("--seeds", type=int, default=5, help="number of noise seeds (0 .. N-1), default 5")
    p.add_argument("--observers", default=",".join(PAPER_OBSERVERS),
                   help="comma-separated observers, default %(default)s (also FTO_reduced, FTO_basic, STA)")
    from ..sim.scenarios import SCENARIOS

    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS), help="scenario, default %(default)s")
    p.add_argument("--param", action="append", metavar="OBS.NAME=V",
                   help="an observer parameter over the scenario's, repeatable: FTO.alpha=0.8, GMO.K=50,80")
    p.add_argument("--params-file", metavar="TOML",
                   help="observer parameters from a TOML file (e.g. the gains `fto-fmi tune` writes); "
                        "--param and --scheme override it")
    p.add_argument("--scheme", choices=SCHEMES,
                   help="discretisation of every observer that has signed-power terms (ESO, FTO family, STA); "
                        f"default {DEFAULT_SCHEME}")
    p.add_argument("--backend", choices=("core", "reference"), default="core",
                   help="observer implementation: compiled core (default) or the NumPy reference")
    p.add_argument("-o", "--out", type=Path, default=Path("out/reproduce"),
                   help="output folder (default: out/reproduce in the current folder)")
    p.add_argument("--plot-format", choices=FORMATS, default="png",
                   help="file format of Figures 3-4 (default %(default)s)")
    add_result_options(p, "Table 1 (table.json's content, with the files written)")
    p.set_defaults(func=run)


def study_params(args: argparse.Namespace, names: list[str]) -> dict[str, dict[str, object]]:
    """Parameters over the scenario's: --params-file (tables of the observers run), --scheme, --param."""
    from ..params_file import merge_params, read_params_file, scheme_params
    from ._common import parse_params

    from_file = read_params_file(args.params_file) if args.params_file else {}
    return merge_params({k: v for k, v in from_file.items() if k in names}, scheme_params(names, args.scheme),
                        parse_params(args.param, names))


def run(args: argparse.Namespace) -> int:
    """Run the study, print the table, write table.json, table.md and the two figures."""
    from ..errors import ParameterError

    if args.seeds < 1:
        raise ParameterError(f"--seeds must be >= 1, got {args.seeds}")
    names = [canonical_name(s) for s in args.observers.split(",") if s.strip()]
    if not names:
        raise ParameterError(f"--observers {args.observers!r}: name at least one observer, e.g. FTO,GMO")
    scenario = get_scenario(args.scenario)
    params = study_params(args, names)
    out: Path = output_dir(args.out)  # checked before minutes of simulation, not after
    bar = progress_bar(args.seeds, "simulating", unit=" seed", scale=False,
                       enabled=sys.stdout.isatty() and not (args.quiet or args.json))

    def stage(name: str, total: int, unit: str = " observer") -> None:
        bar.set_description(name, refresh=False)
        bar.unit = unit
        bar.reset(total=total)

    figures: list[ForkedCall[tuple[Path, Path]]] = []

    def draw_figures(run0: SimRun, estimates: dict[str, np.ndarray]) -> None:
        # Figures 3-4 show the first seed: drawn in a child process while the other seeds simulate
        figures.append(start(partial(paper_figures, run0.samples.t, run0.tau_d, estimates, out,
                                     seed=0, fmt=args.plot_format)))  # the seeds are 0 … N − 1

    try:
        study = run_study(scenario, range(args.seeds), names, backend=args.backend,
                          time_core=args.backend == "core", progress=bar.update, params=params, on_stage=stage,
                          on_first=draw_figures)
        stage("writing table, figures", 2, " file")
        table = format_table(study)
        write_text_atomic(out / "table.json", json.dumps(study.to_dict(), indent=2) + "\n")
        write_text_atomic(out / "table.md", f"# Table 1 — scenario `{scenario.name}`, {args.seeds} seed(s)\n\n"
                          + table)
        bar.update(1)
        fig3, fig4 = figures.pop().result()
        bar.update(1)
    finally:
        for pending in figures:  # the study failed or was interrupted: stop the figures' child
            pending.cancel()
        bar.close()
    files = [out / "table.json", out / "table.md", fig3, fig4]
    emit(args, f"{table}\nwrote {', '.join(map(str, files))}", {**study.to_dict(), "files": files})
    return 0
