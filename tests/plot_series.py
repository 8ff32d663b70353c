"""What a figure of :mod:`fto_fmi.plots` drew for a series, read back from its artists: a short record is a
line, a long one a band (:class:`fto_fmi.plots_band.Band`) covering the line through its envelope points,
with an empty line of the series' style for the legend."""

from __future__ import annotations

import numpy as np


def drawn_points(ax, label: str) -> np.ndarray:  # noqa: ANN001
    """The [n, 2] (t, y) points the series ``label`` was drawn through on ``ax``: the band's envelope
    points, else the line's data."""
    from fto_fmi.plots_band import Band

    bands = [a for a in ax.patches if isinstance(a, Band) and a.get_label() == f"_{label} min/max"]
    if bands:
        assert len(bands) == 1
        return bands[0].points
    lines = [ln for ln in ax.get_lines() if ln.get_label() == label and len(ln.get_xdata())]
    assert len(lines) == 1, f"no series {label!r} on the axes"
    return np.column_stack([lines[0].get_xdata(), lines[0].get_ydata()])


def legend_line(ax, label: str):  # noqa: ANN001, ANN201
    """The line the legend shows for ``label`` (the series' own line, or the band's empty stand-in)."""
    return next(ln for ln in ax.get_lines() if ln.get_label() == label)
