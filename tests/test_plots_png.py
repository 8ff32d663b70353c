"""The figures' own PNG encoder (fto_fmi.plots_png): Pillow decodes its files to the very pixels encoded
(RGB and RGBA, noise and flat areas, one-pixel images, odd sizes), with the dpi and the Software text
matplotlib writes; the figures saved through it — a joint figure, the overview, the fleet figure — have the
pixels of matplotlib's own ``savefig`` PNG of the same figure; bad arrays are one-line errors."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import fto_fmi.plots as plots
from fto_fmi.plots_png import png_bytes


def _decoded(data: bytes) -> tuple[np.ndarray, dict[str, object]]:
    with Image.open(io.BytesIO(data)) as im:
        im.load()
        return np.asarray(im), dict(im.info) | {"mode": im.mode}


@pytest.mark.parametrize("shape", [(1, 1, 3), (7, 5, 3), (64, 33, 4), (704, 1320, 3), (2, 300, 4)])
def test_pillow_decodes_the_pixels_that_were_encoded(shape: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(shape[0] * 31 + shape[1])
    pixels = np.full(shape, 255, dtype=np.uint8)  # a white figure...
    pixels[: shape[0] // 2] = rng.integers(0, 256, (shape[0] // 2, *shape[1:]), dtype=np.uint8)  # ...half noise
    pixels[-1, -1] = 0  # wrap-around of the "up" filter: 0 under 255 and 255 under 0
    data = png_bytes(pixels, dpi=110, text={"Software": "test"})
    back, info = _decoded(data)
    assert info["mode"] == ("RGB" if shape[2] == 3 else "RGBA")
    assert back.shape == pixels.shape and np.array_equal(back, pixels)
    assert info["Software"] == "test"
    assert info["dpi"] == pytest.approx((110, 110), abs=0.01)


def test_a_non_contiguous_view_is_encoded_as_its_pixels() -> None:
    rgba = np.random.default_rng(2).integers(0, 256, (40, 50, 4), dtype=np.uint8)
    assert np.array_equal(_decoded(png_bytes(rgba[..., :3]))[0], rgba[..., :3])


def test_bad_arrays_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match=r"^PNG: need \[h, w, 3 or 4\] uint8 pixels, got float64 \(2, 2, 3\)$"):
        png_bytes(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match=r"^PNG: need \[h, w, 3 or 4\] uint8 pixels, got uint8 \(2, 2\)$"):
        png_bytes(np.zeros((2, 2), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"^PNG: an image needs at least one pixel, got 0 x 3$"):
        png_bytes(np.zeros((3, 0, 3), dtype=np.uint8))


def _savefig_pixels(fig: object, dpi: int) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)  # type: ignore[attr-defined]
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB"))


@pytest.mark.parametrize("figure", ["joint", "overview"])
def test_the_log_figures_have_the_pixels_of_matplotlibs_png(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            figure: str) -> None:
    seen: list[np.ndarray] = []
    real = plots.png_of

    def both(fig: object, dpi: int) -> bytes:
        data = real(fig, dpi)
        seen.append(_savefig_pixels(fig, dpi))
        return data
    monkeypatch.setattr(plots, "png_of", both)
    n = 200_000
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(5)
    ref = np.where((t > 50) & (t < 60), 2.0, 0.0)[:, None] * [1.0, -0.5]
    est = {"FTO": ref + rng.normal(0, 0.05, (n, 2)), "GMO": ref + rng.normal(0, 0.08, (n, 2))}
    if figure == "joint":
        path = plots.joint_figure(tmp_path / "j.png", t, 0, "j0", est, reference=ref, title="τ̂ − τ [N·m]")
    else:
        path = plots.overview_figure(tmp_path / "o.png", t, ["j0", "j1"], est["FTO"], "FTO", reference=ref)
    plots.forget_figures()
    with Image.open(path) as im:
        assert im.mode == "RGB" and im.info["Software"].startswith("Matplotlib version")
        ours = np.asarray(im)
    assert len(seen) == 1 and np.array_equal(ours, seen[0])


def test_the_fleet_figure_has_the_pixels_of_matplotlibs_png(monkeypatch: pytest.MonkeyPatch) -> None:
    from fto_fmi.analysis.fleet import fleet_figure

    seen: list[np.ndarray] = []
    real = plots.png_of
    monkeypatch.setattr(plots, "png_of", lambda fig, dpi: (seen.append(_savefig_pixels(fig, dpi)), real(fig, dpi))[1])
    rows: dict[str, list[object]] = {"observer": [], "robot": [], "joint": [], "lead_in_noise [N*m]": [],
                                     "span [s]": [], "contact_events": [], "collision_events": [], "log": []}
    for k, (robot, noise) in enumerate([("robot-a", 0.01), ("robot-b", 0.012), ("robot-c", 0.2)]):
        for joint in ("shoulder", "elbow"):
            for col, value in zip(rows, ("FTO", robot, joint, noise, 120.0, k, 1, f"log{k}"), strict=True):
                rows[col].append(value)
    png = fleet_figure(rows)
    assert len(seen) == 1
    back, info = _decoded(png)
    assert info["mode"] == "RGB" and np.array_equal(back, seen[0])
