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


def test_a_run_that_ends_during_the_preload_waits_for_it_before_finalising() -> None:
    """A run that ends at once (a log refused: exit 2) while matplotlib is still being imported: the import
    has ended by the time the interpreter finalises (atexit runs after the non-daemon threads are joined),
    so no thread is cut off inside matplotlib's C++ extensions (a SIGABRT, "terminate called without an
    active exception", where a daemon thread is ended by ``pthread_exit``), and the exit code is the run's."""
    code = textwrap.dedent("""
        import atexit, sys
        from fto_fmi.analysis import figure_preload
        figure_preload.start()
        thread = figure_preload._thread
        def at_exit():
            figure = sys.modules.get("matplotlib.figure")
            print(thread.is_alive(), hasattr(figure, "Figure"), flush=True)
        atexit.register(at_exit)
        sys.exit(2)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert (out.returncode, out.stdout.strip(), out.stderr) == (2, "False True", "")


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


def test_the_preload_shortens_only_the_property_docstrings() -> None:
    """The Artist classes imported by the preload have a one-line ``set`` docstring; ``set`` takes every
    property and alias and refuses a property given twice, as before; ``kwdoc`` and the ``set`` of a class
    made afterwards are matplotlib's, and no import hook is left."""
    got = _run("""
        import inspect, sys
        from fto_fmi.analysis import figure_preload
        hooks = len(sys.meta_path)
        figure_preload.start()
        figure_preload.wait()
        from matplotlib import artist
        from matplotlib.lines import Line2D
        line = Line2D([0.0], [0.0])
        line.set(lw=2.5, color="tab:red", linestyle="--")
        try:
            line.set(lw=1.0, linewidth=2.0)
            twice = "accepted"
        except TypeError:
            twice = "refused"
        class Later(Line2D):
            pass
        print(len(sys.meta_path) == hooks, Line2D.set.__doc__ == figure_preload.SHORT_SET_DOC, line.get_linewidth(),
              line.get_linestyle(), twice, "linewidth or lw: float" in artist.kwdoc(Line2D),
              "linewidth" in inspect.signature(Later.set).parameters, "linewidth or lw" in Later.set.__doc__)
    """)
    assert got == "True True 2.5 -- refused True True True"


_FIGURE = """
    import hashlib, sys
    import numpy as np
    from fto_fmi.analysis import figure_preload
    if sys.argv[1] == "preload":
        figure_preload.start()
        figure_preload.wait()
    else:
        import matplotlib.figure
    from fto_fmi.analysis.fleet import fleet_figure
    from fto_fmi.plots import joint_figure
    t = np.arange(3000) / 1000.0
    est = {"FTO": np.column_stack([np.sin(5 * t), np.cos(3 * t)]), "ESO": np.column_stack([t, -t])}
    joint_figure(sys.argv[2], t, 0, "j1", est, title="j1")
    rows = {"observer": ["FTO"], "robot": ["r1"], "joint": ["j1"], "lead_in_noise [N*m]": [0.02],
            "span [s]": [60.0], "contact_events": [3], "collision_events": [1], "log": ["a"]}
    print(hashlib.sha256(open(sys.argv[2], "rb").read() + fleet_figure(rows)).hexdigest())
"""


def test_figures_after_the_preload_are_those_after_a_plain_import(tmp_path: Path) -> None:
    digests = []
    for how in ("preload", "plain"):
        out = subprocess.run([sys.executable, "-c", textwrap.dedent(_FIGURE), how, str(tmp_path / f"{how}.png")],
                             capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert out.returncode == 0, out.stderr
        digests.append(out.stdout.strip())
    assert digests[0] == digests[1]


def test_a_matplotlib_without_the_docstring_hooks_is_left_as_it_is() -> None:
    """A matplotlib.artist that lacks ``kwdoc`` or ``Artist._update_set_signature_and_docstring`` (as one
    that renamed them would) is imported as it is: nothing swapped, nothing to restore."""
    from types import SimpleNamespace

    from fto_fmi.analysis.figure_preload import _ShortDocsFinder

    class Artist:
        @classmethod
        def _update_set_signature_and_docstring(cls) -> None: ...

    def kwdoc(artist: object) -> str:
        return "full"

    for module in (SimpleNamespace(), SimpleNamespace(kwdoc=kwdoc), SimpleNamespace(Artist=type("A", (), {}),
                                                                                   kwdoc=kwdoc),
                   SimpleNamespace(Artist=Artist)):
        finder = _ShortDocsFinder()
        assert finder.swap(module) is False
        finder.restore()
        assert getattr(module, "kwdoc", kwdoc) is kwdoc
    module = SimpleNamespace(Artist=Artist, kwdoc=kwdoc)
    finder = _ShortDocsFinder()
    assert finder.swap(module) is True and module.kwdoc is not kwdoc
    finder.restore()
    assert module.kwdoc is kwdoc and "_update_set_signature_and_docstring" in vars(Artist)
