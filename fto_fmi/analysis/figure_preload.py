"""Matplotlib imported in a background thread while a log is read and estimated.

Importing matplotlib costs about a second of CPU, and an ``analyze`` run with figures paid it twice: in the
child forked to draw the joint figures and the overview (:mod:`fto_fmi.analysis.forked_sinks`), then again in
the parent for ``fleet.png``. Imported here first, while the main thread reads the log (whose zstd and C work
release the GIL), both the child (by inheritance through ``fork``) and the parent find it loaded.
:func:`wait` joins the thread: the sinks call it before they fork (forking is safe only from a
single-threaded process), and every later ``import matplotlib`` would wait on the import lock anyway.
"""

from __future__ import annotations

import gc
import sys
import threading

_thread: threading.Thread | None = None


def _import() -> None:
    """Import the figures' modules with the cyclic garbage collector paused: the import creates ~10⁵
    objects (classes, functions, docstrings) and no garbage, and every 700 of them the collector scans the
    youngest ones again (~15 % of the import's CPU). Paused process-wide while the import runs (the main
    thread meanwhile reads the log into a few large arrays), resumed after it."""
    paused = gc.isenabled()
    gc.disable()
    try:
        import matplotlib.backends.backend_agg  # noqa: F401 - the figures' canvas
        import matplotlib.figure  # noqa: F401 - the figures themselves
    finally:
        if paused:
            gc.enable()


def start() -> None:
    """Begin importing matplotlib in a daemon thread, unless it is loaded or being loaded."""
    global _thread
    if _thread is not None or "matplotlib.figure" in sys.modules:
        return
    _thread = threading.Thread(target=_import, name="fto-preload-matplotlib", daemon=True)
    _thread.start()


def wait() -> None:
    """Join the import thread (no-op when none was started)."""
    global _thread
    if _thread is not None:
        _thread.join()
        _thread = None
