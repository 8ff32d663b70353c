"""A long record is drawn as the band its envelope line covers (fto_fmi.plots_band), not as the line: the
band's pixels hold every pixel of the line, reach no further up or down than the line in any pixel column,
cover every bucket's minimum and maximum at their times, and the legend still shows each series' line style.
"""

from __future__ import annotations

import numpy as np
import pytest
from plot_series import drawn_points, legend_line

import fto_fmi.plots as plots
from fto_fmi.plots_band import grown_outline

DPI = 110


def _record(n: int = 400_000, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """1 kHz noise with heavy tails, a few 0.3 s steps and one one-sample spike."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    y = 0.2 * rng.standard_t(3, n) + np.where((t % 37.0) < 0.3, 4.0, 0.0)
    y[n // 3] = 7.0
    return t, y


def _ink(draw) -> tuple[np.ndarray, object]:  # noqa: ANN001
    """The RGB pixels' darkness (0 white … 1) of a 6 × 3 in figure at DPI with one axes on which ``draw(ax)``
    drew, at fixed limits, and that axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 3.0), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.1, 0.1, 0.8, 0.8))
    ax.set_axis_off()
    draw(ax)
    ax.set_xlim(0.0, 400.0)
    ax.set_ylim(-3.0, 8.0)
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float)
    return 1.0 - rgb.min(axis=-1) / 255.0, ax


@pytest.mark.parametrize("style", [{"color": "tab:blue", "linestyle": "--", "linewidth": 1.0},
                                   {"color": "black", "linestyle": "-", "linewidth": 1.6}])
def test_the_band_holds_every_pixel_of_the_line_and_reaches_as_far(style: dict) -> None:
    t, y = _record()
    band, ax = _ink(lambda ax: plots._draw(ax, t, [("s", y, style)], None, plots.envelope_buckets(ax, "png", DPI)))
    assert drawn_points(ax, "s").shape[0] < t.size  # enveloped...
    from fto_fmi.plots_band import Band

    assert next(b for b in ax.patches if isinstance(b, Band)).drew_band  # ...and dense: drawn as a band
    et, ey = plots.envelope(t, y, plots.envelope_buckets(ax, "png", DPI))
    solid = dict(style, linestyle="-")  # the line's stroke without its gaps: what the band stands for
    line, _ = _ink(lambda ax: ax.plot(et, ey, **solid))
    # the band holds the line's ink (but for the anti-aliased rims of Agg's strokes, which it widens at a
    # zig-zag's acute joins by up to half a pixel)...
    inked = line > 0.1
    held = np.minimum(band, line)[inked].sum() / line[inked].sum()
    assert held > 0.99, held
    # ...and every pixel the line inks, the band inks as much there or in a neighbouring column
    near = np.maximum(band, np.maximum(np.roll(band, 1, axis=1), np.roll(band, -1, axis=1)))
    assert np.all(near >= line - 0.04), float((line - near).max())
    # per pixel column: the band's inked rows reach as far up and down as the line's (to within a pixel; in
    # this or a neighbouring column, for the widened joins), and no further than the line reaches in this
    # or a neighbouring column (a box of a segment that crosses a column diagonally fills its height there)
    def reach(ink: np.ndarray, col: int) -> tuple[int, int]:
        rows = np.flatnonzero(ink[:, col] > 0.5)
        return (int(rows.min()), int(rows.max())) if rows.size else (ink.shape[0], -1)

    for col in range(1, line.shape[1] - 1):
        (top_l, bottom_l), (top_b, bottom_b) = reach(line, col), reach(band, col)
        near_l = [reach(line, c) for c in (col - 1, col, col + 1)]
        near_b = [reach(band, c) for c in (col - 1, col, col + 1)]
        if bottom_l >= 0:
            assert min(r[0] for r in near_b) <= top_l + 1 and max(r[1] for r in near_b) >= bottom_l - 1, col
        if bottom_b >= 0:
            assert top_b >= min(r[0] for r in near_l) - 1 and bottom_b <= max(r[1] for r in near_l) + 1, col


def test_every_buckets_minimum_and_maximum_is_inked_at_its_time() -> None:
    t, y = _record(seed=9)
    ink, ax = _ink(lambda ax: plots._draw(ax, t, [("s", y, {"color": "tab:red"})], None,
                                          plots.envelope_buckets(ax, "png", DPI)))
    buckets = plots.envelope_buckets(ax, "png", DPI)
    size = -(-t.size // buckets)
    height = ink.shape[0]
    for lo in range(0, t.size, size):
        seg = y[lo:lo + size]
        for k in (lo + int(np.argmin(seg)), lo + int(np.argmax(seg))):
            if not -3.0 < y[k] < 8.0:
                continue  # outside the view (the heavy tails' rare far samples)
            x, yy = ax.transData.transform((t[k], y[k]))
            col, row = int(np.floor(x)), int(np.floor(height - yy))  # display y is up, rows down
            assert ink[max(row - 1, 0):row + 2, col].max() > 0.5, (t[k], y[k])


def test_the_legend_shows_each_series_line_style(tmp_path) -> None:  # noqa: ANN001
    t, y = _record(1_000_000)
    est = {"FTO": y[:, None], "ESO": 0.5 * y[:, None], "GMO": -y[:, None]}
    figures: list = []
    real = plots._save

    def keep(fig, path, fmt, dpi):  # noqa: ANN001, ANN202
        figures.append(fig)
        return real(fig, path, fmt, dpi)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plots, "_save", keep)
        plots.joint_figure(tmp_path / "j.png", t, 0, "j0", est, reference=np.zeros((t.size, 1)))
    ax = figures[0].axes[0]
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert labels == ["reference τ_ext", "FTO", "ESO", "GMO"]
    for name in ("FTO", "ESO", "GMO"):
        assert drawn_points(ax, name).shape[0] < t.size
        handle = legend_line(ax, name)
        assert handle.get_linestyle() == plots.OBSERVER_STYLES[name]["linestyle"]
        assert handle.get_color() == plots.OBSERVER_STYLES[name]["color"]
    # first observer on top, as its line was
    from fto_fmi.plots_band import Band

    z = {b.get_label(): b.get_zorder() for b in ax.patches if isinstance(b, Band)}
    assert z["_FTO min/max"] > z["_ESO min/max"] > z["_GMO min/max"] > z["_reference τ_ext min/max"]


def test_the_grown_outline_holds_every_grown_segment_and_no_more() -> None:
    rng = np.random.default_rng(2)
    xa = np.sort(rng.uniform(0, 50, 60))
    xb = xa + rng.uniform(0, 3, 60)
    xb[::7] = xa[::7]  # vertical strokes
    ya, yb = rng.uniform(0, 100, 60), rng.uniform(0, 100, 60)
    ya[11] = np.nan  # a gap
    grow, step = 0.75, 0.25
    polygons = grown_outline(xa, ya, xb, yb, grow, step)
    assert polygons
    ok = np.isfinite(ya)
    for poly in polygons:
        half = len(poly) // 2
        xs, up, down = poly[:half, 0], poly[:half, 1], poly[half:, 1][::-1]
        assert np.all(np.diff(xs) > 0) and np.allclose(poly[half:, 0][::-1], xs)
    xs = np.concatenate([p[:len(p) // 2, 0] for p in polygons])
    up = np.concatenate([p[:len(p) // 2, 1] for p in polygons])
    down = np.concatenate([p[len(p) // 2:, 1][::-1] for p in polygons])
    # every point of every segment, moved by up to ``grow`` either way, lies within the outline
    for k in np.flatnonzero(ok):
        for s in np.linspace(0.0, 1.0, 9):
            px, py = xa[k] + s * (xb[k] - xa[k]), ya[k] + s * (yb[k] - ya[k])
            for ox in (-grow, 0.0, grow):
                j = np.searchsorted(xs, px + ox)
                near = slice(max(j - 1, 0), j + 1)
                assert up[near].min() >= py + grow - 1e-9 and down[near].max() <= py - grow + 1e-9
    # ...and the outline reaches no further than the segments within grow + step of each of its points
    for x, top, bottom in zip(xs, up, down, strict=True):
        lo_x, hi_x = np.clip(x - grow - step, xa, xb), np.clip(x + grow + step, xa, xb)
        reach = ok & (xa <= x + grow + step) & (xb >= x - grow - step)
        slope = np.divide(yb - ya, xb - xa, out=np.zeros_like(xa), where=xb > xa)
        y1 = np.where(xb > xa, ya + (lo_x - xa) * slope, ya)
        y2 = np.where(xb > xa, ya + (hi_x - xa) * slope, yb)
        assert top <= np.maximum(y1, y2)[reach].max() + grow + 1e-9
        assert bottom >= np.minimum(y1, y2)[reach].min() - grow - 1e-9
    assert grown_outline(xa[:1], np.array([np.nan]), xb[:1], yb[:1], 0.5) == []


def test_a_sparse_long_record_is_drawn_as_its_line_pixel_for_pixel() -> None:
    """A long but smooth record (its envelope line rises or falls little per segment) costs no more to
    stroke than to fill: it stays the dashed line main drew, the same pixels as ``ax.plot`` of the envelope."""
    from fto_fmi.plots_band import Band

    t = np.arange(400_000) * 1e-3
    y = 2.0 * np.sin(t / 30.0) + 0.01 * np.random.default_rng(4).standard_normal(t.size)
    style = {"color": "tab:blue", "linestyle": "--", "linewidth": 1.0}
    drawn, ax = _ink(lambda ax: plots._draw(ax, t, [("s", y, style)], None, plots.envelope_buckets(ax, "png", DPI)))
    band = next(b for b in ax.patches if isinstance(b, Band))
    assert not band.drew_band
    et, ey = plots.envelope(t, y, plots.envelope_buckets(ax, "png", DPI))
    line, _ = _ink(lambda ax: ax.plot(et, ey, **style))
    assert np.array_equal(drawn, line)
    tn, yn = _record()
    _, ax = _ink(lambda ax: plots._draw(ax, tn, [("s", yn, style)], None, plots.envelope_buckets(ax, "png", DPI)))
    assert next(b for b in ax.patches if isinstance(b, Band)).drew_band  # the noisy one is a band
