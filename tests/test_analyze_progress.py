"""``analyze``'s progress: every stage of a log (read with the input's size as total, estimate with the
samples read, each writer by name) reaches the listener, the CLI draws it under a pseudo-terminal for one
log and for a batch, and prints nothing of it when stdout is a pipe."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from tty_support import run_in_tty

from fto_fmi.analysis import AnalyzeOptions, analyze_log
from fto_fmi.analysis import progress as progress_mod
from fto_fmi.analysis.progress import watch_read
from fto_fmi.cli.analyze_progress import StageBar

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "logs" / "paper.mcap"
TABLE = ROOT / "logs" / "collision.csv"
FTO_FMI = Path(sys.executable).with_name("fto-fmi")
WRITERS = ("tables", "events", "overview", "plots", "overlay", "report", "summary")


class Recorder:
    """A StageListener that keeps every call (thread-safe)."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self._lock = threading.Lock()

    def begin(self, log: str) -> None:
        with self._lock:
            self.calls.append(("begin", log))

    def stage(self, name: str, total: float | None, unit: str) -> None:
        with self._lock:
            self.calls.append(("stage", name, total, unit))

    def advance(self, done: float, note: str | None = None) -> None:
        with self._lock:
            self.calls.append(("advance", done, note))

    def per_stage(self) -> dict[str, tuple[float | None, float, list[str]]]:
        """stage → (total, sum of advances, notes)."""
        out: dict[str, tuple[float | None, float, list[str]]] = {}
        current = None
        for call in self.calls:
            if call[0] == "stage":
                current = call[1]
                out[current] = (call[2], 0.0, [])
            elif call[0] == "advance" and current is not None:
                total, done, notes = out[current]
                out[current] = (total, done + call[1], notes + ([call[2]] if call[2] else []))
        return out


def test_the_read_stage_follows_the_readers_position_to_the_files_size(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress_mod, "READ_POLL_S", 0.01)
    path = tmp_path / "log.bin"
    path.write_bytes(os.urandom(64 * 1024))
    rec = Recorder()
    with watch_read(path, rec), open(path, "rb") as fh:
        while fh.read(4096):
            time.sleep(0.02)  # slower than the poll: the position is seen part way
    stages = rec.per_stage()
    total, done, _ = stages["read"]
    assert total == done == 64 * 1024
    partial = [c[1] for c in rec.calls if c[0] == "advance"]
    assert len(partial) > 2 and all(0 < d < total for d in partial[:2])  # advanced while reading


def test_analyze_log_reports_read_estimate_and_every_writer(tmp_path: Path) -> None:
    rec = Recorder()
    summary = analyze_log(PAPER, tmp_path, "paper", AnalyzeOptions(), stages=rec)
    assert rec.calls[0] == ("begin", "paper")
    assert [c[1] for c in rec.calls if c[0] == "stage"] == ["read", "estimate", "write"]
    stages = rec.per_stage()
    assert stages["read"][:2] == (PAPER.stat().st_size, PAPER.stat().st_size)
    assert stages["estimate"][:2] == (summary.samples, summary.samples)
    total, done, notes = stages["write"]
    assert total == done == len(WRITERS) and sorted(notes) == sorted(WRITERS)
    assert notes[-2:] == ["report", "summary"]  # the page and summary.json come after the sinks


def test_a_disabled_bar_draws_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    bar = StageBar(enabled=False)
    bar.begin("x")
    bar.stage("read", 100.0, "B")
    bar.advance(50.0)
    bar.close()
    assert capsys.readouterr() == ("", "")


def _run_in_pty(cmd: list[str], timeout: float = 240.0) -> tuple[int, str]:
    """``cmd`` on a pseudo-terminal (tests/tty_support.py); (exit code, all it wrote, one line per redraw)."""
    code, lines = run_in_tty(cmd, timeout=timeout, cwd=str(ROOT), columns=200)
    return code, "\n".join(lines)


def _bar_lines(text: str) -> list[str]:
    return [ln for ln in re.split(r"[\r\n]+", text) if "|" in ln]


def test_cli_shows_every_stage_with_totals_under_a_terminal(tmp_path: Path) -> None:
    code, text = _run_in_pty([str(FTO_FMI), "analyze", str(PAPER), str(TABLE), "-o", str(tmp_path / "out")])
    assert code == 0, text[-2000:]
    lines = _bar_lines(text)
    size = f"{PAPER.stat().st_size / 1e3:.0f}k"  # 390k (tqdm's unit scale)
    assert any(re.search(rf"paper: reading: .*/{size}\s*\[.*B/s", ln) for ln in lines), lines[:5]
    assert any(re.search(r"paper: estimating: .*/4\.00k \[.* samples", ln) for ln in lines)
    assert any(re.search(r"collision: reading: .*/561k", ln) for ln in lines)  # the batch's second log
    assert any(re.search(r"logs: .*2/2|logs: .*2\.00/2\.00", ln) for ln in lines)
    done = [ln for ln in lines if "paper: writing: 100%" in ln and f"{len(WRITERS)}/{len(WRITERS)} [" in ln]
    assert done and all(w in done[-1] for w in WRITERS), lines[-5:]
    assert "reading: 0.00 samples" not in text


def test_cli_quiet_and_json_draw_no_progress_on_a_terminal(tmp_path: Path) -> None:
    # --quiet with every writer (the figures too); --json without the figures (3.8 -> 0.8 CPU-s): the bar is
    # chosen once from the terminal and the two flags (cli/analyze.py), the read, estimate and write stages
    # still all report through it, and figures on a terminal are drawn with --quiet's run and the bar test's
    for flag, extra in (("--quiet", []), ("--json", ["--no-plots"])):
        code, text = _run_in_pty([str(FTO_FMI), "analyze", str(PAPER), "-o", str(tmp_path / flag), flag, *extra])
        assert code == 0, text[-2000:]
        assert not _bar_lines(text) and not any(f"{s}:" in text for s in ("reading", "estimating", "writing"))


def test_cli_prints_no_progress_into_a_pipe(tmp_path: Path) -> None:
    proc = subprocess.run([str(FTO_FMI), "analyze", str(PAPER), "-o", str(tmp_path / "out")], cwd=ROOT,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    for stream in (proc.stdout, proc.stderr):
        assert "\r" not in stream and not any(f"{s}:" in stream for s in ("reading", "estimating", "writing"))
    assert "paper: 4001 samples" in proc.stdout
