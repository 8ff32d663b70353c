"""``analyze``'s figures, read back from the figure's artists (the figure is captured before it is saved):
every event marked or counted, one size for every joint figure, an overview of all joints, the formats."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from plot_series import drawn_points

import fto_fmi.plots as plots
from fto_fmi.detect import Event, Thresholds
from fto_fmi.errors import ParameterError


@pytest.fixture
def captured(monkeypatch: pytest.MonkeyPatch) -> list:
    figures: list = []
    real = plots._save

    def keep(fig, path, fmt, dpi):  # noqa: ANN001, ANN202
        figures.append(fig)
        return real(fig, path, fmt, dpi)

    monkeypatch.setattr(plots, "_save", keep)
    return figures


def _long_log(n_events: int, seconds: float = 1000.0, rate: float = 1000.0):  # noqa: ANN202
    """``seconds`` at ``rate`` Hz, 2 joints of noise, ``n_events`` 20 ms contact events on joint 0 (every
    third also a collision), evenly spread."""
    t = np.arange(int(seconds * rate)) / rate
    rng = np.random.default_rng(1)
    est = rng.normal(0, 0.05, (t.size, 2))
    events = []
    for k, onset in enumerate(np.linspace(1.0, seconds - 1.0, n_events)):
        i = int(onset * rate)
        events.append(Event(0, "j0", "contact", float(t[i]), i, 1.0, float(t[i]), float(t[i + 20]), i + 20))
        if k % 3 == 0:
            events.append(Event(0, "j0", "collision", float(t[i + 2]), i + 2, 2.0, float(t[i + 2]),
                                float(t[i + 15]), i + 15))
    return t, est, events


def _spans(ax) -> list[tuple[float, float]]:  # noqa: ANN001
    """The (x0, x1) of the shaded event spans on an axes (each a rectangle of a collection)."""
    from matplotlib.collections import PolyCollection

    out = []
    for coll in ax.collections:
        if isinstance(coll, PolyCollection):
            for path in coll.get_paths():
                xs = np.asarray(path.vertices)[:, 0]
                out.append((float(np.min(xs)), float(np.max(xs))))
    return out


def test_every_event_of_a_long_log_is_within_a_drawn_span(tmp_path: Path, captured: list) -> None:
    t, est, events = _long_log(3000)
    plots.joint_figure(tmp_path / "j0.png", t, 0, "j0", {"FTO": est}, events=events)
    ax = captured[0].axes[0]
    spans = sorted(_spans(ax))
    assert 0 < len(spans) <= 2 * plots.MAX_SPANS and "not drawn" not in ax.get_title()
    for ev in events:  # merged spans cover every event: nothing is silently left out
        assert any(lo <= ev.onset and ev.end <= hi + 1e-9 for lo, hi in spans), ev


def test_events_beyond_the_span_limit_are_counted_in_the_title(tmp_path: Path, captured: list,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(plots, "MAX_SPANS", 10)
    t, est, events = _long_log(100)
    plots.joint_figure(tmp_path / "j0.png", t, 0, "j0", {"FTO": est}, events=events)
    title = captured[0].axes[0].get_title()
    n_contact = len(plots.event_spans(events, 0, float(t[-1]), (t[-1] - t[0]) / plots.BUCKETS)["contact"])
    n_collision = len(plots.event_spans(events, 0, float(t[-1]), (t[-1] - t[0]) / plots.BUCKETS)["collision"])
    assert f"({n_contact - 10 + n_collision - 10} event spans not drawn)" in title


def test_event_marks_are_not_an_observers_colour() -> None:
    from matplotlib.colors import to_rgb

    observer = {to_rgb(str(s["color"])) for s in plots.OBSERVER_STYLES.values()}
    assert all(to_rgb(str(s["color"])) not in observer for s in plots.EVENT_STYLES.values())


def test_joint_figures_have_one_size_and_long_series_are_enveloped(tmp_path: Path, captured: list) -> None:
    t, est, _ = _long_log(0, seconds=1000.0)
    ref = np.zeros_like(est)
    plots.joint_figure(tmp_path / "a.png", t, 0, "j0", {"FTO": est})
    plots.joint_figure(tmp_path / "b.png", t, 0, "j0", {"FTO": est}, reference=ref)
    sizes = {tuple(f.get_size_inches()) for f in captured}
    assert sizes == {plots.JOINT_FIGSIZE}
    points = drawn_points(captured[0].axes[0], "FTO")
    assert len(points) <= 2 * plots.BUCKETS + 2  # 10⁶ samples drawn as a min/max envelope
    assert np.max(points[:, 1]) == pytest.approx(np.max(est[:, 0]))  # its peaks kept


def test_overview_has_every_joint_thresholds_and_spans(tmp_path: Path, captured: list) -> None:
    t, est, events = _long_log(30, seconds=60.0)
    est = np.tile(est, (1, 4))[:, :7]
    names = [f"j{k}" for k in range(7)]
    thr = Thresholds.explicit(7, 0.2, 0.4)
    path = plots.overview_figure(tmp_path / "overview.svg", t, names, est, "FTO", np.zeros_like(est), thr,
                                 events, fmt="svg")
    assert path.read_bytes()[:5] == b"<?xml"
    fig = captured[0]
    assert [ax.get_ylabel().split("\n")[0] for ax in fig.axes] == names
    assert len(_spans(fig.axes[0])) > 0 and not _spans(fig.axes[1])  # events on joint 0 only
    dashed = [ln for ln in fig.axes[3].get_lines() if ln.get_linestyle() == "--"]
    assert sorted(ln.get_ydata()[0] for ln in dashed) == pytest.approx([-0.4, 0.4])


def test_unknown_plot_format(tmp_path: Path) -> None:
    t, est, _ = _long_log(0, seconds=1.0)
    with pytest.raises(ParameterError, match="plot format 'bmp'"):
        plots.joint_figure(tmp_path / "a.bmp", t, 0, "j0", {"FTO": est}, fmt="bmp")
    assert not any(tmp_path.iterdir())
