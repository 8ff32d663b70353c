"""The min/max envelope that long series are drawn from keeps what an engineer looks for: every bucket's
minimum and maximum at their own times (so every peak and trough of the full series), in time order, and an
isolated one-sample spike still shows in the rendered PNG; the RGB PNG has the pixels matplotlib's own
RGBA PNG has."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from plot_series import drawn_points

import fto_fmi.plots as plots


@pytest.mark.parametrize("n", [2_000_001, 1_000_000, 123_457])
def test_the_envelope_keeps_every_buckets_extremes_in_time_order(n: int) -> None:
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))  # irregular sampling: times are carried, not recomputed
    wide = rng.standard_t(2, (n, 3))  # heavy tails: many isolated extremes; a column of a 2-D array
    y = wide[:, 1]
    et, ey = plots.envelope(t, y)
    assert et.size <= 2 * plots.BUCKETS + 2
    assert np.all(np.diff(et) > 0)  # time order, no sample twice
    # every envelope point is a sample of the series, at its own time
    idx = np.searchsorted(t, et)
    assert np.array_equal(t[idx], et) and np.array_equal(y[idx], ey)
    size = -(-n // plots.BUCKETS)
    for lo in range(0, n, size):  # each bucket's min and max (values and times) are kept
        seg = y[lo:lo + size]
        for k in (lo + int(np.argmin(seg)), lo + int(np.argmax(seg))):
            assert t[k] in set(et[(et >= t[lo]) & (et <= t[min(lo + size, n) - 1])].tolist())
    assert ey.max() == y.max() and ey.min() == y.min()


def test_short_series_are_drawn_whole() -> None:
    t = np.arange(2 * plots.BUCKETS) * 1e-3
    y = np.sin(t)
    et, ey = plots.envelope(t, y)
    assert np.array_equal(et, t) and np.array_equal(ey, y)


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


def test_an_isolated_one_sample_spike_shows_in_the_png(tmp_path: Path) -> None:
    """10⁶ samples of small noise and one sample at +5 N·m: the PNG has the FTO colour well above the noise
    band, at the spike's time column, and nowhere else that high."""
    from matplotlib.colors import to_rgb

    n = 1_000_000
    t = np.arange(n) * 1e-3
    est = np.random.default_rng(7).normal(0.0, 0.02, (n, 1))
    spike = 612_345
    est[spike, 0] = 5.0
    path = plots.joint_figure(tmp_path / "j.png", t, 0, "j0", {"FTO": est}, dpi=110)
    img = _pixels(path)
    red = np.asarray(to_rgb(str(plots.OBSERVER_STYLES["FTO"]["color"]))) * 255
    near = np.abs(img - red).max(axis=-1) < 40  # antialiased: close to the line colour
    rows, cols = np.nonzero(near)
    assert rows.size
    # the noise band (|y| <= ~0.1 of a 0..5 axis) is the lowest red, across the main axes' width
    band_top = np.percentile(rows, 99.5)
    in_band = rows > band_top - 20
    x0, x1 = cols[in_band].min(), cols[in_band].max()
    # red far above the band, right of the legend's corner (its red handle is at the top left)
    high = cols[(rows < band_top - 0.5 * (band_top - rows.min())) & (cols > x0 + 0.1 * (x1 - x0))]
    assert high.size, "the spike is not drawn"
    # ...in one narrow column range, at the spike's time (x from 0 to 1000 s across the main axes)
    assert high.max() - high.min() <= 4
    frac = (float(np.median(high)) - x0) / (x1 - x0)
    assert frac == pytest.approx(t[spike] / t[-1], abs=0.01)


def test_the_rgb_png_has_the_pixels_of_matplotlibs_rgba_png(tmp_path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    x = np.linspace(0, 10, 5000)
    ax.plot(x, np.sin(x), color="tab:red")
    ax.axvspan(2, 3, color="#ffd92f", alpha=0.35)
    ax.set_title("τ̂ − τ [N·m]", y=plots.TITLE_Y)
    fig.savefig(tmp_path / "mpl.png", dpi=110)
    plots._save(fig, tmp_path / "ours.png", "png", 110)
    from PIL import Image

    with Image.open(tmp_path / "ours.png") as im:
        assert im.mode == "RGB" and im.info.get("Software", "").startswith("Matplotlib")
    assert np.array_equal(_pixels(tmp_path / "mpl.png"), _pixels(tmp_path / "ours.png"))


def test_a_png_line_has_two_points_per_pixel_column_at_most(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures: list = []
    real = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, path, fmt, dpi: (figures.append(fig), real(fig, path, fmt, dpi))[1])
    n = 1_000_000
    t = np.arange(n) * 1e-3
    est = np.random.default_rng(3).normal(0.0, 1.0, (n, 1))
    ref = np.where(t > 500.0, 3.0, 0.0)[:, None]  # a disturbance: the figure gets its zoom column
    for fmt in ("png", "svg"):
        plots.joint_figure(tmp_path / f"j.{fmt}", t, 0, "j0", {"FTO": est}, reference=ref, dpi=110, fmt=fmt)
        ax = figures[-1].axes[0]
        columns = ax.get_window_extent().width * 110 / figures[-1].dpi  # the axes' width in PNG pixels
        points = drawn_points(ax, "FTO")
        if fmt == "png":
            assert plots.envelope_buckets(ax, fmt, 110) == int(np.ceil(columns)) < plots.BUCKETS
            assert len(points) <= 2 * np.ceil(columns) + 2
        else:  # a vector figure can be zoomed: the full envelope
            assert plots.envelope_buckets(ax, fmt, 110) == plots.BUCKETS
        assert np.max(points[:, 1]) == np.max(est) and np.min(points[:, 1]) == np.min(est)
