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
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.abc import MetaPathFinder
from importlib.machinery import ModuleSpec, PathFinder
from types import ModuleType
from typing import Any

_thread: threading.Thread | None = None

#: The module whose ``kwdoc`` the import uses for docstrings only.
ARTIST_MODULE = "matplotlib.artist"


def _short_kwdoc(artist: Any) -> str:
    """What the classes' ``set`` docstrings say of their properties while the preload imports them."""
    return "Properties: see matplotlib.artist.kwdoc(...) of the class."


class _ShortKwdocFinder(MetaPathFinder):
    """Finds :data:`ARTIST_MODULE` as the path finder does and, once its code has run, swaps its ``kwdoc``
    for :func:`_short_kwdoc` (the original is kept in ``kwdoc``)."""

    def __init__(self) -> None:
        self.module: ModuleType | None = None
        self.kwdoc: Any = None

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> ModuleSpec | None:
        """The spec of :data:`ARTIST_MODULE` with its loader's ``exec_module`` wrapped; None for others."""
        if fullname != ARTIST_MODULE:
            return None
        spec = PathFinder.find_spec(fullname, path, target)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return None
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run(module)
            self.module, self.kwdoc = module, module.kwdoc
            module.kwdoc = _short_kwdoc  # type: ignore[attr-defined]
        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


@contextmanager
def _short_property_docs() -> Iterator[None]:
    """While the block imports matplotlib, the ``set`` docstring of every Artist class (and the ``%(…:kwdoc)s``
    parts of others') gets one line instead of its table of properties: matplotlib writes those tables by
    inspecting every setter of every class and parsing their docstrings (~20 % of the import's CPU), for
    ``help()`` only; what the classes do is unchanged (``set``'s signature is matplotlib's). ``kwdoc`` is
    matplotlib's own again afterwards. Nothing changes when matplotlib.artist is already imported."""
    if ARTIST_MODULE in sys.modules:
        yield
        return
    finder = _ShortKwdocFinder()
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)
        if finder.module is not None:
            finder.module.kwdoc = finder.kwdoc  # type: ignore[attr-defined]


def _import() -> None:
    """Import the figures' modules with the cyclic garbage collector paused and short property docstrings
    (:func:`_short_property_docs`): the import creates ~10⁵ objects (classes, functions, docstrings) and no
    garbage, and every 700 of them the collector scans the youngest ones again (~15 % of the import's CPU).
    Paused process-wide while the import runs (the main thread meanwhile reads the log into a few large
    arrays), resumed after it."""
    paused = gc.isenabled()
    gc.disable()
    try:
        with _short_property_docs():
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
