"""Across logs: ``OUT/fleet.parquet`` (one row per log × observer × joint), ``OUT/events.parquet`` (every
event of every log) and ``OUT/fleet.png`` (noise floor and event rate per robot and joint).

A log's robot is the folder it is stored in (fleets keep each robot's logs under its own prefix, e.g.
``s3://bucket/robot-07/*.mcap``); ``robot_model`` is the model it was analysed with. Times in s, torques
in N·m, rates in Hz and events per minute.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

from .arrow_columns import column, table
from .store import OutputRoot
from .summary import LogSummary

FLEET_FILE = "fleet.parquet"
EVENTS_FILE = "events.parquet"
PLOT_FILE = "fleet.png"
LEVELS = ("contact", "collision")

#: A noise floor this many times the fleet's median for the joint marks the robot in fleet.png.
NOISE_OUTLIER = 3.0

#: inches right of the bars for the joints' legend in fleet.png.
LEGEND_WIDTH = 1.2


def robot_of(summary: LogSummary) -> str:
    """The robot a log belongs to: the name of the folder it is stored in ("-" for in-memory samples)."""
    if not summary.log:
        return "-"
    parts = summary.log.rstrip("/").rsplit("/", 2)
    return parts[-2] if len(parts) >= 2 and parts[-2] else "-"


def fleet_rows(summaries: Sequence[LogSummary]) -> dict[str, list[Any]]:
    """The fleet table: column (with unit) → one value per log × observer × joint."""
    cols: dict[str, list[Any]] = {k: [] for k in (
        "log", "path", "robot", "robot_model", "observer", "joint", "t_start [s]", "span [s]", "samples",
        "rate [Hz]", "reference", "rmse [N*m]", "peak_error [N*m]", "noise_std [N*m]", "lead_in_noise [N*m]",
        "contact_threshold [N*m]", "collision_threshold [N*m]", "contact_events", "collision_events",
        "contact_episodes", "contact_missed", "contact_false_alarms", "contact_mean_delay [s]",
        "contact_max_delay [s]", "collision_episodes", "collision_missed", "collision_false_alarms",
        "collision_mean_delay [s]", "collision_max_delay [s]", "resets", "warnings")}
    for s in summaries:
        n_warnings = len(s.warnings())
        for obs_name, obs in s.observers.items():
            for jn, j in obs.joints.items():
                row: dict[str, Any] = {
                    "log": s.name, "path": s.log, "robot": robot_of(s), "robot_model": s.robot.model,
                    "observer": obs_name, "joint": jn, "t_start [s]": s.time_span[0], "span [s]": s.duration,
                    "samples": s.samples, "rate [Hz]": s.rate_hz, "reference": s.reference, "rmse [N*m]": j.rmse,
                    "peak_error [N*m]": j.peak_error, "noise_std [N*m]": j.noise_std,
                    "lead_in_noise [N*m]": j.lead_in_noise, "resets": s.resets.count, "warnings": n_warnings}
                for level in LEVELS:
                    upper = None
                    if obs.thresholds is not None:
                        upper = obs.thresholds.get(level, {}).get(jn, {}).get("upper")
                    row[f"{level}_threshold [N*m]"] = upper
                    row[f"{level}_events"] = j.events.get(level, 0)
                    score = (j.detection or {}).get(level)
                    row[f"{level}_episodes"] = score.episodes if score else None
                    row[f"{level}_missed"] = score.missed if score else None
                    row[f"{level}_false_alarms"] = score.false_alarms if score else None
                    row[f"{level}_mean_delay [s]"] = score.mean_delay if score else None
                    row[f"{level}_max_delay [s]"] = score.max_delay if score else None
                for k in cols:
                    cols[k].append(row[k])
    return cols


def _fleet_schema(pa: Any) -> Any:
    f64, i64, s = pa.float64(), pa.int64(), pa.string()
    strings = {"log", "path", "robot", "robot_model", "observer", "joint"}
    ints = {"samples", "resets", "warnings", "contact_events", "collision_events", "contact_episodes",
            "contact_missed", "contact_false_alarms", "collision_episodes", "collision_missed",
            "collision_false_alarms"}
    fields = []
    for name in fleet_rows([]):
        fields.append((name, s if name in strings else i64 if name in ints else
                       pa.bool_() if name == "reference" else f64))
    return pa.schema(fields)


def events_rows(root: OutputRoot, summaries: Sequence[LogSummary]) -> Any:
    """Every event of every log (from each log's events.csv) as one Arrow table, with log and robot."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    schema = pa.schema([("log", pa.string()), ("robot", pa.string()), ("observer", pa.string()),
                        ("joint", pa.string()), ("level", pa.string()), ("onset [s]", pa.float64()),
                        ("end [s]", pa.float64()), ("duration [s]", pa.float64()), ("peak [N*m]", pa.float64()),
                        ("peak_time [s]", pa.float64())])
    types = {f.name: f.type for f in schema}
    tables = []
    for s in summaries:
        with root.open_binary(f"{s.name}/events.csv") as fh:
            data = fh.read()
        t = pacsv.read_csv(io.BytesIO(data), convert_options=pacsv.ConvertOptions(
            column_types={k: v for k, v in types.items() if k not in ("log", "robot")},
            strings_can_be_null=False))
        n = t.num_rows
        t = t.add_column(0, "robot", column(pa, [robot_of(s)] * n, pa.string()))
        t = t.add_column(0, "log", column(pa, [s.name] * n, pa.string()))
        t = t.select(schema.names)
        # the CSV was read with the schema's types: a cast (which imports pyarrow.compute, ~0.15 s) only for
        # a file whose columns came out otherwise
        tables.append(t if t.schema.equals(schema) else t.cast(schema))
    return pa.concat_tables(tables) if tables else table(pa, {name: [] for name in schema.names}, schema)


def _parquet_bytes(table: Any) -> bytes:
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def write_fleet(root: OutputRoot, summaries: Sequence[LogSummary], plots: bool = True) -> list[str]:
    """Write fleet.parquet, events.parquet (pyarrow needed: else nothing) and fleet.png (``plots``);
    return the files written."""
    try:
        import pyarrow as pa
    except ImportError:
        return []
    rows = fleet_rows(summaries)
    root.write_bytes(FLEET_FILE, _parquet_bytes(table(pa, rows, _fleet_schema(pa))))
    root.write_bytes(EVENTS_FILE, _parquet_bytes(events_rows(root, summaries)))
    files = [FLEET_FILE, EVENTS_FILE]
    if plots and summaries:
        root.write_bytes(PLOT_FILE, fleet_figure(rows))
        files.append(PLOT_FILE)
    return files


def fleet_figure(rows: dict[str, list[Any]], dpi: int = 100) -> bytes:
    """PNG bytes: per robot (x) and joint (bars) the median noise floor of the first observer (N·m, log
    scale; a robot NOISE_OUTLIER × above the fleet's median for a joint is marked) and its event rate
    (contact + collision events per minute of log)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..plots import png_of

    first = rows["observer"][0]
    keep = [i for i, o in enumerate(rows["observer"]) if o == first]
    robots = sorted({rows["robot"][i] for i in keep})
    joints = list(dict.fromkeys(rows["joint"][i] for i in keep))
    noise = np.full((len(robots), len(joints)), np.nan)
    rate = np.zeros((len(robots), len(joints)))
    for r, robot in enumerate(robots):
        for j, joint in enumerate(joints):
            sel = [i for i in keep if rows["robot"][i] == robot and rows["joint"][i] == joint]
            floors = [rows["lead_in_noise [N*m]"][i] for i in sel if rows["lead_in_noise [N*m]"][i] is not None]
            if floors:
                noise[r, j] = float(np.median(floors))
            minutes = sum(rows["span [s]"][i] for i in sel) / 60.0
            events = sum(rows["contact_events"][i] + rows["collision_events"][i] for i in sel)
            rate[r, j] = events / minutes if minutes > 0 else 0.0
    rotate = len(robots) > 8
    # fixed margins (inches) instead of tight_layout (which lays every text out once more: ~0.3 s): the
    # joints' legend in a column of its own right of the bars (never over one, no "best" search), rotated
    # robot names given room by their length (≈ 0.06 in of height per character at 45°)
    width = max(6.0, 1.0 + 0.5 * len(robots) * max(1, len(joints)) ** 0.5) + LEGEND_WIDTH
    height = 6.4
    bottom = 0.75 + (0.06 * max(len(r) for r in robots) if rotate else 0.0)
    fig = Figure(figsize=(width, height + (bottom - 0.75)))
    FigureCanvasAgg(fig)
    height = fig.get_figheight()
    ax_noise, ax_rate = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=1.15 / width, right=1 - (LEGEND_WIDTH + 0.1) / width, bottom=bottom / height,
                        top=1 - 0.4 / height, hspace=0.35 / ((height - bottom - 0.4) / 2))
    x = np.arange(len(robots))
    width = 0.8 / max(1, len(joints))
    fleet_median = np.nanmedian(noise, axis=0) if np.isfinite(noise).any() else np.full(len(joints), np.nan)
    for j, joint in enumerate(joints):
        pos = x - 0.4 + width * (j + 0.5)
        ax_noise.bar(pos, np.nan_to_num(noise[:, j], nan=0.0), width, label=joint, color=f"C{j % 10}")
        ax_rate.bar(pos, rate[:, j], width, label=joint, color=f"C{j % 10}")
        if np.isfinite(fleet_median[j]) and fleet_median[j] > 0:
            bad = np.flatnonzero(noise[:, j] > NOISE_OUTLIER * fleet_median[j])
            for r in bad.tolist():
                ax_noise.annotate("noisy", (pos[r], noise[r, j]), ha="center", va="bottom", color="tab:red",
                                  fontsize="small")
    if np.isfinite(noise).any() and np.nanmin(noise[noise > 0], initial=np.inf) < np.inf:
        from matplotlib.ticker import LogFormatter

        ax_noise.set_yscale("log")
        # plain numbers (0.04, 0.1) on the log axis, labelled as the log scale's default labels them: its
        # 10⁻¹ notation would build the mathtext parser, ~0.4 s, for these labels alone
        ax_noise.yaxis.set_major_formatter(LogFormatter(10))
        ax_noise.yaxis.set_minor_formatter(LogFormatter(10, labelOnlyBase=False))
        top = float(np.nanmax(noise))
        ax_noise.set_ylim(top=top * 1.6)  # room for the "noisy" marks above the highest bar
    ax_noise.set_ylabel(f"noise floor σ [N·m]\n({first}, lead-in, median of logs)")
    # y given: no search for tick labels above the axes (there are none), ~0.1 s less per title
    ax_noise.set_title(f"fleet: {len(set(rows['log']))} logs, {len(robots)} robots", y=1.0)
    ax_rate.set_ylabel("events per minute\n(contact + collision)")
    ax_rate.set_xticks(x, robots, rotation=45 if rotate else 0, ha="right" if rotate else "center")
    ax_rate.set_xlabel("robot (the folder of its logs)")
    for ax in (ax_noise, ax_rate):
        ax.grid(True, axis="y", alpha=0.3)
    ax_noise.legend(title="joint", fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                    borderaxespad=0.0)
    return png_of(fig, dpi)



