"""The HTML report of ``analyze``: what the page holds, that it fetches nothing, and what a browser shows.

The browser test renders the page in headless Chromium (Debian's ``chromium-headless-shell`` or
``chromium``; ``.ci/run`` installs it) and reads the screenshot's pixels: the results table's header colour
near the top, the FTO line's colour (matplotlib's tab:red) where the figures are."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from fto_fmi.cli import main
from fto_fmi.report import MAX_EVENTS, render_index, render_report

ROOT = Path(__file__).resolve().parents[1]
BROWSERS = ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome")
TABLE_HEAD = (0xD7, 0xE3, 0xF4)  # th background in the report's style
TAB_RED = (0xD6, 0x27, 0x28)  # matplotlib tab:red, the FTO line of every figure


@pytest.fixture(scope="module")
def analysed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    assert main(["analyze", str(ROOT / "logs" / "collision.mcap"), "--out", str(out)]) == 0
    return out / "collision"


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def test_page_holds_table_figures_events_warnings_and_links(analysed: Path) -> None:
    s = _summary(analysed)
    page = render_report(s, s["outputs"])
    for name in ("FTO", "ESO", "GMO"):
        assert f"<td class=\"name\">{name}</td>" in page
    assert "0.3043" in page  # FTO joint1 RMSE (N·m), as analyze prints it
    assert "<img src=\"joint1.png\"" in page and "<img src=\"joint2.png\"" in page
    for out in s["outputs"]:
        assert f"<a href=\"{out}\">" in page
    assert page.count("<h3>") == 3 and "FTO: 4 event(s)" in page
    # standalone: nothing fetched, nothing run
    assert not re.search(r"(src|href)=\"(https?:)?//", page) and "<script" not in page


def test_names_are_escaped_and_unlisted_events_counted() -> None:
    event = {"joint": 0, "joint_name": "<b>j</b>", "level": "contact", "onset": 1.0, "end": None,
             "peak": 2.0, "peak_time": 1.1, "duration": None}
    s = {"name": "<script>alert(1)</script>", "joints": ["<b>j</b>"], "samples": 10, "time_span": [0, 1],
         "observers": {"FTO": {"joints": {"<b>j</b>": {"rmse": None, "events": {"contact": 1}}},
                               "events": [event] * (MAX_EVENTS + 5), "events_total": MAX_EVENTS + 5,
                               "warnings": ["noise floor <0.1> unmeasured"]}}}
    page = render_report(s, [])
    assert "<script>" not in page and "&lt;script&gt;" in page and "<b>j</b>" not in page
    assert "5 more event(s) not listed here" in page and "open" in page
    assert "noise floor &lt;0.1&gt; unmeasured" in page


def test_analyze_writes_the_report_the_overview_and_an_index(tmp_path: Path) -> None:
    logs = ROOT / "logs"
    (tmp_path / "nope.mcap").write_bytes(b"not an MCAP file at all")
    assert main(["analyze", str(logs / "collision.mcap"), str(logs / "paper.csv"), str(tmp_path / "nope.mcap"),
                 "--out", str(tmp_path / "out"), "--plot-format", "svg"]) == 2  # one bad log: listed as failed
    tmp_path = tmp_path / "out"
    for name in ("collision", "paper"):
        s = _summary(tmp_path / name)
        assert s["outputs"][:3] == ["estimates.csv", "estimates.parquet", "events.csv"]
        assert {"overview.svg", "joint1.svg", "report.html", "summary.json"} <= set(s["outputs"])
        page = (tmp_path / name / "report.html").read_text()
        assert "<img src=\"overview.svg\"" in page and page.index("overview.svg") < page.index("joint1.svg")
    index = (tmp_path / "index.html").read_text()
    assert "<a href=\"collision/report.html\">collision</a>" in index and "nope.mcap" in index
    # --no-report writes no page, checked without the figures (7.3 -> 5.6 CPU-s for this test): a run without
    # the figures still writes the page and the index (the second run), so the first one's lack is --no-report's
    assert main(["analyze", str(logs / "paper.csv"), "--out", str(tmp_path / "b"), "--no-report",
                 "--no-plots"]) == 0
    assert not list((tmp_path / "b").rglob("*.html"))
    assert main(["analyze", str(logs / "paper.csv"), "--out", str(tmp_path / "c"), "--no-plots"]) == 0
    assert {p.relative_to(tmp_path / "c").as_posix() for p in (tmp_path / "c").rglob("*.html")} == {
        "index.html", "paper/report.html"}


def test_index_links_each_log_and_lists_failures(analysed: Path) -> None:
    page = render_index([("collision", _summary(analysed))], {"bad.mcap": "not an MCAP file"})
    assert "<a href=\"collision/report.html\">collision</a>" in page
    assert "bad.mcap: not an MCAP file" in page and "2 log(s)" in page


def _browser() -> str | None:
    return next((b for b in BROWSERS if shutil.which(b)), None)


def _pixels(shot: Path, colour: tuple[int, int, int], tol: int = 12) -> np.ndarray:
    """Row indices of the screenshot's pixels within ``tol`` (sum of |ΔRGB|) of ``colour``."""
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    hit = np.abs(img - np.array(colour)).sum(axis=2) <= tol
    return np.nonzero(hit)[0]


def test_browser_shows_the_table_and_the_figures(analysed: Path, tmp_path: Path) -> None:
    browser = _browser()
    if browser is None:
        pytest.skip("no headless Chromium installed (apt-get install chromium-headless-shell)")
    report = analysed / "report.html"  # as analyze wrote it
    shot = tmp_path / "shot.png"
    run = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                          "--allow-file-access-from-files", f"--screenshot={shot}", "--window-size=1200,2400",
                          report.as_uri()], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    head_rows = _pixels(shot, TABLE_HEAD)
    red_rows = _pixels(shot, TAB_RED, tol=40)
    assert head_rows.size > 5000 and head_rows.min() < 400  # the results table, near the top
    assert red_rows.size > 2000  # the figures were loaded and drawn (a broken image has no tab:red)
    assert np.median(red_rows) > head_rows.min()  # below the table
