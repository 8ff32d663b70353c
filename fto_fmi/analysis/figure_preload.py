"""Matplotlib imported in a background thread while a log is read and estimated.

Importing matplotlib costs about a second of CPU, and an ``analyze`` run with figures paid it twice: in the
child forked to draw the joint figures and the overview (:mod:`fto_fmi.analysis.forked_sinks`), then again in
the parent for ``fleet.png``. Imported here first, while the main thread reads the log (whose zstd and C work
release the GIL), both the child (by inheritance through ``fork``) and the parent find it loaded.
:func:`wait` joins the thread: the sinks call it before they fork (forking is safe only from a
single-threaded process), and every later ``import matplotlib`` would wait on the import lock anyway.
"""

from __future__ import annotations

import sys
import threading

_thread: threading.Thread | None = None


def _import() -> None:
    import matplotlib.backends.backend_agg  # noqa: F401 - the figures' canvas
    import matplotlib.figure  # noqa: F401 - the figures themselves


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
