"""matplotlib imported in a background thread while a log is read: joined before the figures fork."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_the_preload_leaves_matplotlib_loaded_and_one_thread() -> None:
    got = _run("""
        import sys, threading
        from fto_fmi.analysis import figure_preload
        assert "matplotlib.figure" not in sys.modules
        figure_preload.start()
        figure_preload.start()  # a second start is a no-op
        figure_preload.wait()
        print(threading.active_count(), "matplotlib.figure" in sys.modules)
    """)
    assert got == "1 True"


def test_an_analysis_with_figures_forks_them_after_the_preload(tmp_path: Path) -> None:
    """The in-process batch starts the import, the sinks join it and still fork the figures (the child's pid
    differs from the parent's), and every figure is written."""
    got = _run(f"""
        import os
        from fto_fmi.analysis import forked_sinks
        from fto_fmi.analysis.batch import analyze_logs
        from fto_fmi.analysis.options import AnalyzeOptions
        forks = []
        real = forked_sinks.start
        def spy(*args, **kwargs):
            forks.append(os.getpid())
            return real(*args, **kwargs)
        forked_sinks.start = spy
        analyze_logs(["logs/collision.mcap"], {str(tmp_path)!r}, AnalyzeOptions())
        print(len(forks))
    """)
    assert got == "1"
    written = {p.name for p in (tmp_path / "collision").iterdir()}
    assert {"overview.png", "joint1.png", "joint2.png"} <= written, written
