"""A long record's envelope line drawn as filled polygons that cover every pixel the line would.

The figures of :mod:`fto_fmi.plots` reduce a record longer than two points per pixel column to each
column's minimum and maximum in time order (:func:`fto_fmi.plots.envelope`). The line through those points
zig-zags the band's height in every column, and Agg strokes those ~2 strokes per column one by one (~40 ms a
noisy series at 12 in × 110 dpi, dashed or solid). Here each segment of that line is swept by a square of
half the line's width — which holds the segment's stroke, round caps and joins included — and the union of
those is filled as one path, per x from its lowest to its highest point: ~13 ms (stroking the union's outline
instead would cost as much as the line again: its edges are as jagged). Where the line leaves a gap between
an up- and a down-stroke the band fills it; otherwise it reaches as far as the line, in the same columns.

The growing is done when drawn, in display pixels (the axes' view is known only then), on a grid of
:data:`GRID_STEP` pixels; a sparse line (its segments rising or falling less than :data:`DENSE_PX` pixels
on average, e.g. a smooth or little-noisy record) is cheap to stroke and is drawn as the line itself, as
before.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.patches import PathPatch
from matplotlib.path import Path

#: Mean rise or fall (pixels) of a line's segments above which it is drawn as its band: a line whose
#: segments rise or fall less is about as cheap to stroke as the band to fill, and stays a line.
DENSE_PX = 16.0

#: Pixels between the outline's vertices along x (each covers what the segments reach within a step). Half
#: a pixel: Agg fills a noisy band's outline in about half the time it takes at a quarter (its cost grows
#: with the vertices and the rows each edge crosses); the band reaches at most a quarter pixel further
#: sideways, within tests/test_plots_band.py's pixel of the line.
GRID_STEP = 0.5


def grown_outline(xa: np.ndarray, ya: np.ndarray, xb: np.ndarray, yb: np.ndarray, grow: float,
                  step: float = GRID_STEP) -> list[np.ndarray]:
    """The outline of the segments (xa, ya)–(xb, yb) (display pixels, xa ≤ xb; segments with a non-finite
    end are left out) each grown by ``grow`` on every side (the segment swept by a square of half-side
    ``grow``, which holds its stroke of width 2·``grow``, round caps and joins included): one closed polygon
    [m, 2] per run of x they cover, sampled on a grid of ``step`` pixels (each grid point takes the range the
    grown segments cover within ``step`` of it, so nothing is lost between points), the upper edge left to
    right then the lower edge back."""
    ok = np.isfinite(xa) & np.isfinite(ya) & np.isfinite(xb) & np.isfinite(yb)
    if not ok.any():
        return []
    xa, ya, xb, yb = xa[ok], ya[ok], xb[ok], yb[ok]
    # from the grid point at or left of a grown segment's left end to the one at or right of its right end;
    # each takes what the grown segments cover within a step of it, so the straight edge to the next point
    # stays outside everything between them
    reach = grow + step
    origin = float(np.floor((xa - grow).min()))
    first = np.floor((xa - grow - origin) / step).astype(np.int64)
    last = np.maximum(first, np.ceil((xb + grow - origin) / step).astype(np.int64))
    counts = last - first + 1
    seg = np.repeat(np.arange(xa.size), counts)
    offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    cells = first[seg] + offsets  # every grid point each grown segment reaches
    x = origin + step * cells
    # the part of the segment within ``reach`` of the grid point, and its y at both ends
    dx = xb - xa
    slope = np.divide(yb - ya, dx, out=np.zeros_like(dx), where=dx > 0)
    lo_x = np.clip(x - reach, xa[seg], xb[seg])
    hi_x = np.clip(x + reach, xa[seg], xb[seg])
    vertical = dx[seg] <= 0
    y_lo = np.where(vertical, ya[seg], ya[seg] + (lo_x - xa[seg]) * slope[seg])
    y_hi = np.where(vertical, yb[seg], ya[seg] + (hi_x - xa[seg]) * slope[seg])
    size = int(last.max()) + 1
    upper = np.full(size, -np.inf)
    lower = np.full(size, np.inf)
    np.maximum.at(upper, cells, np.maximum(y_lo, y_hi) + grow)
    np.minimum.at(lower, cells, np.minimum(y_lo, y_hi) - grow)
    xs = origin + step * np.arange(size)
    covered = upper > -np.inf
    edges = np.flatnonzero(np.diff(np.concatenate([[False], covered, [False]]).astype(np.int8)))
    polygons = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        polygons.append(np.concatenate([np.column_stack([xs[a:b], upper[a:b]]),
                                        np.column_stack([xs[a:b][::-1], lower[a:b][::-1]])]))
    return polygons


class Band(PathPatch):
    """The line through ``times`` (s), ``values`` (data units) in ``line_style`` (Line2D properties: colour,
    dash, width): drawn as that line while it is sparse (its segments rise or fall less than
    :data:`DENSE_PX` pixels on average at the axes' view, where stroking costs no more than the band), else
    as the band it covers (:func:`grown_outline` of its segments, grown by half the line's width);
    ``points`` are the line's points [n, 2] (for the axes' data limits)."""

    def __init__(self, times: np.ndarray, values: np.ndarray, line_style: dict[str, Any], **kwargs: Any) -> None:
        self.points = np.column_stack([times, values])
        self._line_style = line_style
        self._half_width_pt = 0.5 * float(line_style.get("linewidth", 1.0))
        self.drew_band = False  #: whether the last draw filled the band (else it stroked the line)
        super().__init__(Path(np.zeros((0, 2))), linewidth=0, edgecolor="none", facecolor=line_style.get("color"),
                         zorder=line_style.get("zorder", 2), **kwargs)

    def draw(self, renderer: Any) -> None:
        """Stroke the line, or fill its grown segments (their outline computed in display pixels at the
        axes' current view)."""
        axes = self.axes
        if axes is None or not self.get_visible() or len(self.points) < 2:
            return
        to_pixels = axes.transData
        xy = to_pixels.transform(self.points)
        rise = np.abs(np.diff(xy[:, 1]))
        self.drew_band = bool(np.nanmean(rise) > DENSE_PX) if np.isfinite(rise).any() else False
        if not self.drew_band:
            self._as_line(axes).draw(renderer)
            return
        a, b = xy[:-1], xy[1:]  # each segment's ends, the left one first
        left = a[:, 0] <= b[:, 0]
        start, end = np.where(left[:, None], a, b), np.where(left[:, None], b, a)
        polygons = grown_outline(start[:, 0], start[:, 1], end[:, 0], end[:, 1],
                                 renderer.points_to_pixels(self._half_width_pt))
        if not polygons:
            return
        vertices = to_pixels.inverted().transform(np.concatenate(polygons))
        codes = np.concatenate([np.r_[Path.MOVETO, np.full(len(p) - 1, Path.LINETO)] for p in polygons])
        self.set_path(Path(vertices, codes))
        super().draw(renderer)

    def _as_line(self, axes: Any) -> Any:
        """The line itself, on ``axes`` as ``Axes.plot`` would put it (made once)."""
        line = getattr(self, "_line", None)
        if line is None:
            from matplotlib.lines import Line2D

            line = Line2D(self.points[:, 0], self.points[:, 1], **self._line_style)
            line.set_figure(axes.figure)
            line.axes = axes
            line.set_transform(axes.transData)
            line.set_clip_path(axes.patch)
            self._line = line
        return line
