"""A figure drawn on the axes the previous figure of the same layout left behind (``fto_fmi.plots`` keeps
them per thread) has the pixels of the same figure drawn on fresh axes — after a figure of other data,
another layout in between, or a figure that failed half-way."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import fto_fmi.plots as plots
from fto_fmi.detect import Event, Thresholds


def _log(seed: int, n: int = 30_000, rate: float = 1000.0) -> dict[str, object]:
    """Two joints, a reference with one step disturbance per joint, three noisy estimates of it, thresholds
    and a few events: what a joint figure and an overview show."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    ref = np.zeros((n, 2))
    ref[(t > 7.0 + seed) & (t < 9.0 + seed), 0] = 3.0 + seed
    ref[(t > 15.0) & (t < 15.5), 1] = -2.0 - seed
    est = {name: ref + rng.normal(0.0, 0.05 * (k + 1), ref.shape) for k, name in enumerate(("FTO", "ESO", "GMO"))}
    thr = Thresholds(contact_upper=np.array([0.4, 0.3]), contact_lower=np.array([0.3, 0.2]),
                     collision_upper=np.array([1.2, 0.9]), collision_lower=np.array([1.0, 0.8]))
    events = [Event(0, "j1", "contact", 7.01 + seed, int((7.01 + seed) * rate), 3.0, 7.2 + seed, 9.0 + seed,
                    int((9.0 + seed) * rate)),
              Event(1, "j2", "collision", 15.02, 15_020, -2.0, 15.1, None, None)]
    return {"t": t, "ref": ref, "est": est, "thr": thr, "events": events}


def _joint(path: Path, log: dict[str, object], joint: int, reference: bool = True, fmt: str = "png") -> Path:
    return plots.joint_figure(path, log["t"], joint, f"j{joint + 1}", log["est"],  # type: ignore[arg-type]
                              log["ref"] if reference else None, log["thr"], log["events"],  # type: ignore[arg-type]
                              title=f"log: j{joint + 1}", fmt=fmt)


def _overview(path: Path, log: dict[str, object], observer: str) -> Path:
    return plots.overview_figure(path, log["t"], ["j1", "j2"], log["est"][observer], observer,  # type: ignore[arg-type, index]
                                 log["ref"], log["thr"], log["events"], title=f"overview {observer}")  # type: ignore[arg-type]


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    """The pixels of the joint figures the tests compare with, each drawn on fresh axes (nothing kept): log
    0's and log 1's joint 1 ("a0", "b0"), log 1's joint 2 ("b1"), log 0's joint 2 without the reference
    ("a1-noref"); drawn once for the module (the tests before each drew the ones they needed)."""
    folder = tmp_path_factory.mktemp("fresh")
    a, b = _log(0), _log(1)
    pixels = {}
    for name, draw in {"a0": lambda p: _joint(p, a, 0), "b0": lambda p: _joint(p, b, 0),
                       "b1": lambda p: _joint(p, b, 1),
                       "a1-noref": lambda p: _joint(p, a, 1, reference=False)}.items():
        plots.forget_figures()
        pixels[name] = _pixels(draw(folder / f"{name}.png"))
    plots.forget_figures()
    return pixels


@pytest.fixture(autouse=True)
def _fresh() -> None:
    plots.forget_figures()
    yield
    plots.forget_figures()


def test_reused_joint_figures_have_the_pixels_of_fresh_ones(tmp_path: Path, fresh: dict[str, np.ndarray]) -> None:
    a, b = _log(0), _log(1)
    _joint(tmp_path / "a0.png", a, 0)                                  # leaves its 2x2 axes behind
    _joint(tmp_path / "a1-noref.png", a, 1, reference=False)           # another layout in between
    reused = {"b0": _pixels(_joint(tmp_path / "b0.png", b, 0)), "b1": _pixels(_joint(tmp_path / "b1.png", b, 1)),
              "a1-noref": _pixels(_joint(tmp_path / "a1-noref-2.png", a, 1, reference=False))}
    for name, img in reused.items():
        assert img.shape == fresh[name].shape and np.array_equal(img, fresh[name]), name
    # and reuse does draw the new data: the two joints' figures differ
    assert not np.array_equal(reused["b0"], reused["b1"])


def test_a_reused_overview_has_the_pixels_of_a_fresh_one(tmp_path: Path) -> None:
    a, b = _log(0), _log(2)
    fresh = _pixels(_overview(tmp_path / "fresh.png", b, "GMO"))
    plots.forget_figures()
    _overview(tmp_path / "first.png", a, "FTO")
    _joint(tmp_path / "between.png", a, 0)
    assert np.array_equal(_pixels(_overview(tmp_path / "again.png", b, "GMO")), fresh)


def test_a_figure_that_failed_is_not_reused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           fresh: dict[str, np.ndarray]) -> None:
    a = _log(0)

    def broken(*_args: object, **_kw: object) -> object:
        raise RuntimeError("disk full")
    with monkeypatch.context() as m:
        m.setattr(plots, "_save", broken)
        with pytest.raises(RuntimeError, match="disk full"):
            _joint(tmp_path / "never.png", _log(3), 0)
    assert np.array_equal(_pixels(_joint(tmp_path / "after.png", a, 0)), fresh["a0"])


def test_threads_draw_on_figures_of_their_own(tmp_path: Path, fresh: dict[str, np.ndarray]) -> None:
    """Figures drawn in two threads at once (the sinks' threads when no child can be forked): each thread
    has its own kept figures, and every image is the one drawn alone on fresh axes."""
    logs = [_log(0), _log(1)]
    alone = [fresh["a0"], fresh["b0"]]
    got: dict[str, np.ndarray] = {}
    errors: list[BaseException] = []

    def draw(k: int) -> None:
        try:
            for rep in range(3):
                got[f"{k}-{rep}"] = _pixels(_joint(tmp_path / f"t{k}-{rep}.png", logs[k], 0))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
    threads = [threading.Thread(target=draw, args=(k,)) for k in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=120)
    assert not errors and len(got) == 6
    for key, img in got.items():
        assert np.array_equal(img, alone[int(key[0])]), key


def test_a_reused_figure_writes_the_same_svg(tmp_path: Path) -> None:
    """Vector output from a kept figure: the same drawing commands (marker and clip-path ids aside, which
    matplotlib salts at random)."""
    import re

    a, b = _log(0), _log(1)
    fresh = _joint(tmp_path / "fresh.svg", b, 1, fmt="svg").read_text()
    plots.forget_figures()
    _joint(tmp_path / "a.png", a, 1)
    again = _joint(tmp_path / "again.svg", b, 1, fmt="svg").read_text()

    def strip(text: str) -> str:
        text = re.sub(r"<dc:date>[^<]*</dc:date>", "", text)
        return re.sub(r"\b[mp][0-9a-f]{10}\b", "id", text)
    assert strip(again) == strip(fresh)
