"""Per-joint PNG plots of an analysis, in the style of the paper's Figures 3–4.

Top panel: τ̂_ext of every observer (and the reference τ_ext when known) against time, with the detection
thresholds of the first observer and its event onsets; bottom panel (reference known): the estimation
error τ̂ − τ. Long records are drawn as the band their min/max envelope per pixel column covers
(:mod:`fto_fmi.plots_band`), so peaks stay visible and a 10⁶-sample plot takes well under a second.
Matplotlib's object API on the Agg canvas (no pyplot state, safe in worker processes); files are written
atomically.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_path
from .detect import Event, Thresholds

#: Colour and dash per observer, so the plots read in print as well as on screen.
OBSERVER_STYLES: dict[str, dict[str, object]] = {
    "FTO": {"color": "tab:red", "linestyle": "-"},
    "ESO": {"color": "tab:orange", "linestyle": ":"},
    "GMO": {"color": "tab:blue", "linestyle": "--"},
    "NDOB": {"color": "tab:green", "linestyle": "-."},
    "STA": {"color": "tab:purple", "linestyle": "-"},
    "FTO_reduced": {"color": "tab:brown", "linestyle": "-"},
    "FTO_basic": {"color": "tab:pink", "linestyle": "-"},
}

#: Envelope buckets per line at most (a PNG gets one per pixel column of its axes, fewer where narrower).
BUCKETS = 1000

#: zlib level of the PNGs: 1 encodes several times faster than the default 6, files ~1.5x larger.
PNG_COMPRESS_LEVEL = 1

#: Shaded spans drawn per joint for the events; events closer than one envelope bucket merge into one span,
#: and past this many spans the rest are counted in the panel's title instead of drawn.
MAX_SPANS = 400

#: Event spans: areas, not lines, in colours no observer uses — a contact shades the panel's height, a
#: collision a strip along its top edge, so both stay readable where they overlap.
EVENT_STYLES: dict[str, dict[str, object]] = {
    "contact": {"color": "#ffd92f", "alpha": 0.35},
    "collision": {"color": "#5e6fae", "alpha": 0.9, "ymin": 0.93, "ymax": 1.0},
}

#: File formats of the figures.
FORMATS = ("png", "svg", "pdf")

#: Every per-joint figure has this size (inches), with or without reference and zoom.
JOINT_FIGSIZE = (12.0, 6.4)

#: Axes titles sit here (axes units), where matplotlib puts them when no tick label is above the axes (none
#: is in these figures); given, matplotlib skips its search for such labels at every draw (~0.1 s a figure).
TITLE_Y = 1.0


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to the minimum and maximum of each of ``buckets`` equal index ranges, in time order.

    Records of at most 2·buckets samples are returned unchanged.
    """
    t = np.asarray(t)
    y = np.asarray(y)
    n = t.size
    if buckets < 1 or n <= 2 * buckets:
        return t, y
    y = np.ascontiguousarray(y)  # a column of an [N, n] array: argmin/argmax run 3x faster on a copy
    size = -(-n // buckets)
    full = (n // size) * size
    parts_t, parts_y = [], []
    if full:
        yb = y[:full].reshape(-1, size)
        base = np.arange(yb.shape[0]) * size
        i_min = base + np.argmin(yb, axis=1)
        i_max = base + np.argmax(yb, axis=1)
        idx = np.stack([np.minimum(i_min, i_max), np.maximum(i_min, i_max)], axis=1).reshape(-1)
        parts_t.append(t[idx])
        parts_y.append(y[idx])
    if full < n:
        rest = np.arange(full, n)
        idx = np.unique([rest[np.argmin(y[full:])], rest[np.argmax(y[full:])]])
        parts_t.append(t[idx])
        parts_y.append(y[idx])
    return np.concatenate(parts_t), np.concatenate(parts_y)


def _style(name: str, k: int) -> dict[str, object]:
    default = {"color": f"C{k % 10}", "linestyle": "-"}
    return dict(OBSERVER_STYLES.get(name, default))


def _zoom_window(t: np.ndarray, joint: int, reference: np.ndarray | None,
                 events: Sequence[Event]) -> tuple[float, float] | None:
    """[onset − 0.05, onset + 0.25] s around the first reference onset on the joint (|τ| above 2 % of its
    peak), else around the first event."""
    onset: float | None = None
    if reference is not None:
        mag = np.abs(reference[:, joint])
        on = np.flatnonzero(mag > 0.02 * mag.max()) if mag.max() > 0 else np.zeros(0, dtype=int)
        if on.size:
            onset = float(t[on[0]])
    if onset is None:
        first = [e.onset for e in events if e.joint == joint]
        onset = first[0] if first else None
    if onset is None:
        return None
    lo, hi = max(float(t[0]), onset - 0.05), min(float(t[-1]), onset + 0.25)
    return (lo, hi) if hi > lo and (hi - lo) < 0.8 * float(t[-1] - t[0]) else None


def envelope_buckets(ax: object, fmt: str, dpi: int) -> int:
    """Envelope buckets for a line on ``ax``: one per pixel column of the axes in a PNG of ``dpi`` (the
    minimum and maximum of each column are what the column shows), at most :data:`BUCKETS`; a vector format
    (zoomable) gets :data:`BUCKETS`."""
    if fmt != "png":
        return BUCKETS
    width_in = ax.get_position().width * ax.get_figure().get_figwidth()  # type: ignore[attr-defined]
    return max(1, min(BUCKETS, int(np.ceil(width_in * dpi))))


def _draw(ax: object, t: np.ndarray, series: Sequence[tuple[str, np.ndarray, dict[str, object]]],
          window: tuple[float, float] | None, buckets: int = BUCKETS) -> None:
    """Plot each (label, y, style) on ax, restricted to the window (s): as a line, or past 2·``buckets``
    samples as the band its :func:`envelope` of ``buckets`` covers (:func:`_draw_band`)."""
    if window is not None:
        lo, hi = np.searchsorted(t, window[0]), np.searchsorted(t, window[1], side="right")
        t = t[lo:hi]
    for label, y, style in series:
        yy = y if window is None else y[lo:hi]
        et, ey = envelope(t, yy, buckets)
        if et.size == t.size:
            ax.plot(et, ey, label=label, **style)  # type: ignore[attr-defined]
        else:
            _draw_band(ax, et, ey, label, style)


def _draw_band(ax: Any, et: np.ndarray, ey: np.ndarray, label: str, style: Mapping[str, object]) -> None:
    """A long record on ax as the band its envelope line (``et``, ``ey``: :func:`envelope`'s points)
    covers, filled in the line's colour, or as that line where it is sparse (:class:`fto_fmi.plots_band.Band`),
    at the line's z-order and with its data limits; in the legend an empty line of the series' style
    (colour, dash, width) under ``label``.

    The line zig-zags between each pixel column's minimum and maximum and costs Agg ~3× the band. Dashes
    cannot be seen in such a zig-zag; they stay in the legend and in the zoom column, drawn from every
    sample."""
    from .plots_band import Band

    band = Band(et, ey, dict(style), label=f"_{label} min/max")
    # add_artist, not add_patch: the data limits from the points in one call (add_patch walks a patch's path
    # segment by segment in Python)
    ax.add_artist(band)
    ax.update_datalim(band.points)
    ax.plot([], [], label=label, **style)  # the legend's handle; also asks for the autoscale the band needs


def event_spans(events: Sequence[Event], joint: int, t_end: float, resolution: float
                ) -> dict[str, list[tuple[float, float]]]:
    """Per level, the events of ``joint`` as (start, end) spans (s), merged where they lie closer than
    ``resolution`` s (an event still open ends at ``t_end``)."""
    spans: dict[str, list[tuple[float, float]]] = {level: [] for level in EVENT_STYLES}
    for level in spans:
        merged = spans[level]
        for ev in sorted((e for e in events if e.joint == joint and e.level == level), key=lambda e: e.onset):
            lo, hi = ev.onset, float(t_end if ev.end is None else ev.end)
            hi = max(hi, lo + resolution)  # a one-sample event stays visible
            if merged and lo - merged[-1][1] <= resolution:
                merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
            else:
                merged.append((lo, hi))
    return spans


def _shade(ax: object, spans: Mapping[str, Sequence[tuple[float, float]]], window: tuple[float, float] | None,
           label: bool) -> int:
    """Shade the event spans on ax (those within ``window``), one collection of rectangles per level (x in
    data, y in axes units, as ``axvspan`` draws them, but one artist instead of hundreds); return how many
    were not drawn (beyond :data:`MAX_SPANS` per level)."""
    from matplotlib.collections import PolyCollection

    left = 0
    for level, style in EVENT_STYLES.items():
        shown = [sp for sp in spans.get(level, ()) if window is None or (sp[1] >= window[0] and sp[0] <= window[1])]
        drawn = shown[:MAX_SPANS]
        if drawn:
            y0, y1 = float(style.get("ymin", 0.0)), float(style.get("ymax", 1.0))  # type: ignore[arg-type]
            verts = [((lo, y0), (lo, y1), (hi, y1), (hi, y0)) for lo, hi in drawn]
            spans_artist = PolyCollection(verts, transform=ax.get_xaxis_transform(),  # type: ignore[attr-defined]
                                          facecolors=style["color"], alpha=style["alpha"], linewidths=0,
                                          edgecolors="none", zorder=0, label=f"{level} event" if label else None)
            ax.add_collection(spans_artist, autolim=False)  # type: ignore[attr-defined]
        left += max(0, len(shown) - MAX_SPANS)
    return left


def _save(fig: object, path: str | Path, fmt: str, dpi: int) -> Path:
    from .errors import ParameterError

    if fmt not in FORMATS:
        raise ParameterError(f"plot format {fmt!r}: choose from {', '.join(FORMATS)}")
    target = Path(path)
    with atomic_path(target) as tmp:
        if fmt == "png":
            _save_png(fig, tmp, dpi)
        else:
            fig.savefig(tmp, format=fmt, dpi=dpi)  # type: ignore[attr-defined]
    return target


def _save_png(fig: object, path: Path, dpi: int) -> None:
    """The figure as a PNG file (:func:`png_of`)."""
    path.write_bytes(png_of(fig, dpi))


def png_of(fig: object, dpi: int) -> bytes:
    """The figure as RGB PNG bytes (zlib level :data:`PNG_COMPRESS_LEVEL`, :mod:`fto_fmi.plots_png`'s
    encoder): drawn once on its Agg canvas at ``dpi``, the alpha channel dropped (the figure is opaque:
    every pixel's alpha is 255), so the encoder has a quarter less to filter and compress (a smaller
    file, the same pixels as matplotlib's RGBA PNG); a transparent figure keeps its alpha."""
    import matplotlib

    from .plots_png import opaque_rgb, png_bytes

    fig.set_dpi(dpi)  # type: ignore[attr-defined]
    canvas = fig.canvas  # type: ignore[attr-defined]
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    rgb = opaque_rgb(rgba)
    pixels = rgba if rgb is None else rgb
    return png_bytes(pixels, dpi, {"Software": f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"},
                     PNG_COMPRESS_LEVEL)


#: The figures of this thread, one per layout, kept for the next figure of that layout (see
#: :func:`_reused_figure`).
_FIGURES = threading.local()


def _new_figure(size: tuple[float, float]) -> Any:
    """A figure of ``size`` (inches) on its own Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


@contextmanager
def _reused_figure(key: tuple[object, ...], make: Callable[[], tuple[Any, Any]]) -> Iterator[tuple[Any, Any]]:
    """(figure, axes) of the layout ``key``: the one this thread drew last with that layout, emptied of the
    data it showed, or ``make()``'s. Creating the axes and their ticks is most of a figure's cost before it
    is drawn (~0.3 s of a 4-axes figure); the axes, their ticks, grids and labels' text objects are kept,
    the lines, collections, texts and legends removed and the data limits forgotten, so the next figure is
    drawn as on fresh axes (the same pixels: tests/test_plots_reuse.py). A figure whose drawing failed is
    not kept."""
    figures: dict[tuple[object, ...], tuple[Any, Any, float]] = _FIGURES.__dict__.setdefault("by_layout", {})
    kept = figures.pop(key, None)
    if kept is None:
        fig, axes = make()
        dpi = fig.get_dpi()
    else:
        fig, axes, dpi = kept
        fig.set_dpi(dpi)  # as created: a PNG's dpi is set when it is saved
        _empty(axes)
    yield fig, axes
    figures[key] = (fig, axes, dpi)


def _empty(axes: Any) -> None:
    """Remove what the last figure drew on these axes (lines, collections, patches, texts, legend), their
    data limits and view limits (back to a fresh axes' 0–1, autoscaled)."""
    for ax in axes.flat:
        for artist in [*ax.lines, *ax.collections, *ax.patches, *ax.texts]:
            artist.remove()
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
        ax.relim()
        ax.set_xlim(0.0, 1.0, auto=True)  # the limits a fresh axes has: the next figure's lines and threshold
        ax.set_ylim(0.0, 1.0, auto=True)  # lines meet the same view as on fresh axes (the same round-off)


def forget_figures() -> None:
    """Drop the figures this thread keeps for reuse."""
    _FIGURES.__dict__.pop("by_layout", None)


def overview_figure(path: str | Path, t: np.ndarray, joint_names: Sequence[str], estimate: np.ndarray,
                    observer: str, reference: np.ndarray | None = None, thresholds: Thresholds | None = None,
                    events: Sequence[Event] = (), title: str = "", fmt: str = "png", dpi: int = 110) -> Path:
    """All joints in one figure, one row each on a shared time axis: ``observer``'s τ̂_ext [N, n] (N·m),
    the reference when known, its collision thresholds and every event as a shaded span."""
    t = np.asarray(t, dtype=float)
    n = len(joint_names)
    height = 1.0 + 1.55 * n

    def make() -> tuple[Any, Any]:
        fig = _new_figure((12, height))
        axes = fig.subplots(n, 1, squeeze=False, sharex=True)
        fig.subplots_adjust(left=0.8 / 12, right=1 - 0.2 / 12, bottom=0.5 / height, top=1 - 0.45 / height,
                            hspace=0.35)
        for ax in axes.flat:
            ax.grid(True, alpha=0.3)
        return fig, axes
    with _reused_figure(("overview", n), make) as (fig, grid):
        return _overview(fig, grid[:, 0], path, t, joint_names, estimate, observer, reference, thresholds, events,
                         title, fmt, dpi)


def _overview(fig: Any, axes: Any, path: str | Path, t: np.ndarray, joint_names: Sequence[str],
              estimate: np.ndarray, observer: str, reference: np.ndarray | None, thresholds: Thresholds | None,
              events: Sequence[Event], title: str, fmt: str, dpi: int) -> Path:
    """:func:`overview_figure` drawn on the axes of ``fig`` (one per joint)."""
    span = float(t[-1] - t[0]) if t.size > 1 and t[-1] > t[0] else 1.0
    unmarked = 0
    style = _style(observer, 0) | {"linewidth": 0.9, "zorder": 3}
    for j, (ax, name) in enumerate(zip(axes, joint_names, strict=True)):
        series = [(observer, estimate[:, j], style)]
        if reference is not None:
            series.insert(0, ("reference τ_ext", reference[:, j], {"color": "black", "linewidth": 1.2, "zorder": 2}))
        _draw(ax, t, series, None, envelope_buckets(ax, fmt, dpi))
        if thresholds is not None:
            hi = float(thresholds.pair("collision")[1][j])
            for sign in (1, -1):
                ax.axhline(sign * hi, color="grey", linestyle="--", linewidth=0.7, zorder=1,
                           label="collision threshold" if sign > 0 else None)
        unmarked += _shade(ax, event_spans(events, j, float(t[-1]), span / BUCKETS), None, label=j == 0)
        ax.set_ylabel(f"{name}\n[N·m]", fontsize="small")
        ax.set_xlim(float(t[0]), float(t[0]) + span)
    axes[-1].set_xlabel("time t [s]")
    axes[0].legend(loc="upper left", fontsize="x-small", ncol=5)  # a fixed corner: "best" costs ~0.4 s
    note = f" ({unmarked} event spans not drawn)" if unmarked else ""
    fig.suptitle((title or f"{observer}: external torque estimate, every joint") + note, fontsize="medium")
    return _save(fig, path, fmt, dpi)


def joint_figure(path: str | Path, t: np.ndarray, joint: int, joint_name: str,
                 estimates: Mapping[str, np.ndarray], reference: np.ndarray | None = None,
                 thresholds: Thresholds | None = None, events: Sequence[Event] = (),
                 title: str = "", dpi: int = 110, fmt: str = "png") -> Path:
    """Write one joint's figure: estimates (N·m) vs time (s) [+ reference], and the error panel if known.

    ``estimates``: observer name → τ̂_ext [N, n]; ``reference``: τ_ext [N, n] or None; ``thresholds`` and
    ``events`` are the detection of the first observer named in ``estimates`` (drawn as lines and marks).
    A right-hand column zooms on the first disturbance of the joint, as the paper's figures do.
    """
    t = np.asarray(t, dtype=float)
    has_ref = reference is not None
    zoom = _zoom_window(t, joint, reference, events)
    n_rows, n_cols = (2 if has_ref else 1), (2 if zoom else 1)
    width, height = JOINT_FIGSIZE

    def make() -> tuple[Any, Any]:
        fig = _new_figure((width, height))
        # fixed margins (inches): constrained layout would cost ~0.5 s per figure on long records
        axes = fig.subplots(n_rows, n_cols, squeeze=False,
                            gridspec_kw={"width_ratios": [2.2, 1]} if zoom else None)
        fig.subplots_adjust(left=0.8 / width, right=1 - 0.2 / width, bottom=0.55 / height, top=1 - 0.35 / height,
                            hspace=0.75 / height * n_rows, wspace=0.18)
        for a in axes.flat:
            a.grid(True, alpha=0.3)
        return fig, axes
    with _reused_figure(("joint", n_rows, n_cols), make) as (fig, axes):
        return _joint(fig, axes, zoom, path, t, joint, joint_name, estimates, reference, thresholds, events, title,
                      dpi, fmt)


def _joint(fig: Any, axes: Any, zoom: tuple[float, float] | None, path: str | Path, t: np.ndarray, joint: int,
           joint_name: str, estimates: Mapping[str, np.ndarray], reference: np.ndarray | None,
           thresholds: Thresholds | None, events: Sequence[Event], title: str, dpi: int, fmt: str) -> Path:
    """:func:`joint_figure` drawn on the axes of ``fig`` ([rows, columns]: a row for the error when
    ``reference`` is known, a column for the ``zoom`` window when there is one)."""
    has_ref = reference is not None
    n_rows, n_cols = axes.shape
    names = list(estimates)
    t_span = float(t[-1] - t[0]) if t.size > 1 else 1.0
    spans = event_spans(events, joint, float(t[-1]), t_span / BUCKETS)
    top: list[tuple[str, np.ndarray, dict[str, object]]] = []
    err: list[tuple[str, np.ndarray, dict[str, object]]] = []
    if has_ref:
        assert reference is not None
        top.append(("reference τ_ext", reference[:, joint],
                    {"color": "black", "linewidth": 1.6, "zorder": 1}))
    for k, name in enumerate(names):
        style = _style(name, k) | {"linewidth": 1.0, "zorder": 2 + len(names) - k}  # first observer on top
        top.append((name, estimates[name][:, joint], style))
        if has_ref:
            assert reference is not None
            err.append((name, estimates[name][:, joint] - reference[:, joint], style))
    for col in range(n_cols):
        window = zoom if col == 1 else None
        ax = axes[0, col]
        _draw(ax, t, top, window, envelope_buckets(ax, fmt, dpi))
        if thresholds is not None and names:
            for level, ls in (("contact", ":"), ("collision", "--")):
                hi = float(thresholds.pair(level)[1][joint])
                for sign in (1, -1):
                    ax.axhline(sign * hi, color="grey", linestyle=ls, linewidth=0.8, zorder=0,
                               label=f"{names[0]} {level} threshold" if sign > 0 else None)
        unmarked = _shade(ax, spans, window, label=col == 0)
        note = f" ({unmarked} event spans not drawn)" if unmarked else ""
        ax.set_title(((title or f"{joint_name}: external torque estimate") if col == 0 else
                      f"zoom on the first disturbance ({window[0]:.2f}–{window[1]:.2f} s)") + note,  # type: ignore[index]
                     y=TITLE_Y)
        ax.set_ylabel("external torque τ_ext [N·m]")
        if has_ref:
            _draw(axes[1, col], t, err, window, envelope_buckets(axes[1, col], fmt, dpi))
            axes[1, col].axhline(0.0, color="black", linewidth=0.8)
            axes[1, col].set_title(f"{joint_name}: estimation error" if col == 0
                                   else "estimation error (zoom)", y=TITLE_Y)
            axes[1, col].set_ylabel("estimation error τ̂ − τ [N·m]")
        for row in range(n_rows):
            a = axes[row, col]
            a.set_xlim(*(window if window is not None else
                         (float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)))
            if row == n_rows - 1:
                a.set_xlabel("time t [s]")
    # a fixed corner: "best" tests every line's points against each candidate box (~0.4 s a figure)
    axes[0, 0].legend(loc="upper left", fontsize="small", ncol=2)
    if has_ref:
        axes[1, 0].legend(loc="upper left", fontsize="small", ncol=2)
    return _save(fig, path, fmt, dpi)
