"""``fto-fmi tune``: every observer's gains at matched residual noise, and Table 1 measured there.

For a scenario (default: the paper's, over --seeds noise seeds) or a log with a reference torque, each
observer's gains are scaled (on a log scale, along its time-scaling line) until its residual noise on the
disturbance-free interval equals a target: the FTO's at its base gains, or --noise. Then RMSE, detection
delays and settling are reported at the base gains and at matched noise. Writes OUT/tuned.toml (the tuned
gains, for `analyze --params-file` and `reproduce --params-file`), OUT/table.md and OUT/table.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..atomic import write_text_atomic
from ..errors import ParameterError
from ..observers import PAPER_OBSERVERS, SCHEMES, canonical_name
from ._common import (
    add_log_arguments,
    add_result_options,
    add_robot_arguments,
    emit,
    output_dir,
    parse_floats,
    parse_params,
)

if TYPE_CHECKING:
    from ..robots.base import RobotModel
    from ..samples import JointSamples
    from ..tune import Score, Tuned


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``tune``."""
    p = sub.add_parser("tune", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group()
    from ..sim.scenarios import SCENARIOS

    src.add_argument("--scenario", default=None, choices=sorted(SCENARIOS),
                     help="simulated scenario (default: paper)")
    src.add_argument("--log", metavar="LOG", help="a log with a reference torque instead of a scenario")
    p.add_argument("--seeds", type=int, default=3, help="noise seeds of the scenario (0 .. N-1), default 3")
    p.add_argument("--observers", default=",".join(PAPER_OBSERVERS),
                   help="comma-separated observers, default %(default)s")
    p.add_argument("--noise", metavar="NM", help="target residual noise std (N·m), one value or one per joint "
                                                 "(default: the FTO's at its base gains)")
    p.add_argument("--param", action="append", metavar="OBS.NAME=V", help="a base parameter, repeatable")
    p.add_argument("--params-file", metavar="TOML", help="base parameters from a TOML file")
    p.add_argument("--scheme", choices=SCHEMES, help="discretisation of the observers with signed powers")
    add_robot_arguments(p)
    add_log_arguments(p)
    p.add_argument("-o", "--out", type=Path, default=Path("out/tune"),
                   help="output folder (default: out/tune in the current folder)")
    add_result_options(p, "the tuned gains and scores (table.json's content, with the files written)")
    p.set_defaults(func=run)


def _records(args: argparse.Namespace) -> tuple[list[JointSamples], RobotModel, dict[str, dict[str, object]],
                                                 str, tuple[float, float] | None]:
    """(samples per record, robot, base parameters of the source, description, score window)."""
    if args.log is None:
        from ..sim.scenarios import get_scenario

        if args.seeds < 1:
            raise ParameterError(f"--seeds must be >= 1, got {args.seeds}")
        sc = get_scenario(args.scenario or "paper")
        runs = [sc.run(seed).samples for seed in range(args.seeds)]
        return (runs, sc.robot(), {k: dict(v) for k, v in sc.observers.items()},
                f"scenario `{sc.name}`, {args.seeds} seed(s)", sc.score_window)
    from ..analysis import AnalyzeOptions, read_samples
    from ..logs.gaps import check_max_gap
    from ..robots.select import robot_from_args
    from ._common import parse_names

    opts = AnalyzeOptions(robot=args.robot, urdf=args.urdf, robot_params=args.robot_params,
                          joints=parse_names(args.joints, "--joints"), joint_map=args.joint_map, dbc=args.dbc,
                          topic=args.topic, allow_truncated=args.allow_truncated, clock=args.clock,
                          max_gap=check_max_gap(args.max_gap))
    samples = read_samples(args.log, opts)
    robot = robot_from_args(args.robot, args.urdf, joint_names=opts.joints, samples=samples,
                            params=args.robot_params)
    return [samples], robot, {}, f"log `{Path(args.log).name}`", None


def _cell(values: list[float] | list[float | None], ms: bool = False) -> str:
    return ", ".join("-" if v is None else (f"{1e3 * v:.1f}" if ms else f"{v:.4f}") for v in values)


def format_tables(base: list[Score], tuned: list[Score], tunes: list[Tuned], source: str) -> str:
    """The base-gain and the matched-noise tables (Markdown) with the tuned bandwidth factors."""
    head = ("| observer | RMSE per joint (N·m) | noise std (N·m) | contact delay (ms) | collision delay (ms) "
            "| settling (ms) | missed, false |")
    out = []
    for title, rows in ((f"At the base (paper) gains — {source}", base),
                        (f"At matched noise — {source}", tuned)):
        out += [f"### {title}", "", head, "|" + "---|" * 7]
        for r in rows:
            out.append(f"| {r.observer} | {_cell(list(r.rmse))} | {_cell(list(r.noise))} "
                       f"| {_cell(r.contact_delay, True)} | {_cell(r.collision_delay, True)} "
                       f"| {_cell(r.settling, True)} | {r.missed}, {r.false_alarms} |")
        out.append("")
    out += ["Bandwidth factors s (gains × s^order) and target noise per joint:", ""]
    for t in tunes:
        out.append(f"- {t.observer}: s = {_cell(list(t.scale))}; noise {_cell(list(t.noise))} "
                   f"(target {_cell(list(t.target))})")
        out += [f"  - warning: {w}" for w in t.warnings]
    return "\n".join(out) + "\n"


def run(args: argparse.Namespace) -> int:
    """Tune, score, write tuned.toml, table.md, table.json; print the tables."""
    from dataclasses import asdict

    from ..observers import make_observer
    from ..params_file import merge_params, read_params_file, scheme_params, write_params_file
    from ..tune import prepare, score, tune

    names = [canonical_name(s) for s in args.observers.split(",") if s.strip()]
    if not names:
        raise ParameterError(f"--observers {args.observers!r}: name at least one observer, e.g. FTO,GMO")
    target = parse_floats(args.noise, "--noise")
    out: Path = output_dir(args.out)
    started = time.perf_counter()
    samples, robot, source_params, source, window = _records(args)
    everyone = sorted(set(names) | {"FTO"})
    from_file = read_params_file(args.params_file) if args.params_file else {}
    base = merge_params(source_params, from_file, scheme_params(everyone, args.scheme),
                        parse_params(args.param, everyone))
    records = prepare(samples, robot)
    tunes = tune(records, names, base, target)
    n = records[0].terms.n
    base_scores = [score(make_observer(name, n, **base.get(name, {})), records, window) for name in names]
    tuned_scores = [score(make_observer(t.observer, n, **t.params), records, window) for t in tunes]
    elapsed = time.perf_counter() - started
    table = format_tables(base_scores, tuned_scores, tunes, source)
    header = (f"fto-fmi tune: gains at matched residual noise, {source}\n"
              f"target noise std per joint (N·m): {', '.join(f'{v:.6g}' for v in tunes[0].target)}\n"
              "use with: fto-fmi analyze --params-file FILE ... / fto-fmi reproduce --params-file FILE")
    toml_path = write_params_file(out / "tuned.toml", {t.observer: t.params for t in tunes}, header)
    write_text_atomic(out / "table.md", f"# Table 1 at matched noise\n\n{table}")
    write_text_atomic(out / "table.json", json.dumps({
        "source": source, "elapsed_s": elapsed, "tuned": [asdict(t) for t in tunes],
        "base": [asdict(s) for s in base_scores], "matched": [asdict(s) for s in tuned_scores]}, indent=2) + "\n")
    files = [toml_path, out / "table.md", out / "table.json"]
    emit(args, f"{table}\ntuned in {elapsed:.1f} s; wrote {', '.join(map(str, files))}",
         {**json.loads((out / "table.json").read_text()), "files": files})
    return 0
