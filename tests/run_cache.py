"""Artefacts made once per test run and shared by every pytest-xdist worker (e.g. the Panda's FMUs).

The controlling pytest process makes one folder for the run (:func:`start_run`, called by conftest's
``pytest_configure``) and hands it to its workers in the environment; :func:`made_once` builds an artefact
into a sub-folder of it under an exclusive file lock, so the first worker that needs it builds it and the
others wait for it and reuse it. Without xdist the one process is its own controller. The folder is removed
when the controlling process ends (:func:`end_run`).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

ENV = "FTO_TESTS_RUN_DIR"
_owned: list[Path] = []


def start_run() -> None:
    """Make the run's shared folder unless an enclosing process (the xdist controller) already did."""
    if os.environ.get(ENV) and Path(os.environ[ENV]).is_dir():
        return
    d = Path(tempfile.mkdtemp(prefix="fto-tests-run-"))
    os.environ[ENV] = str(d)
    _owned.append(d)


def end_run() -> None:
    """Remove the shared folder if this process made it."""
    while _owned:
        shutil.rmtree(_owned.pop(), ignore_errors=True)


def run_dir() -> Path:
    """The run's shared folder (made on first use when no controller made one, e.g. outside pytest)."""
    if not os.environ.get(ENV) or not Path(os.environ[ENV]).is_dir():
        start_run()
    return Path(os.environ[ENV])


def made_once(name: str, build: Callable[[Path], None]) -> Path:
    """The folder ``name`` of the run, filled by ``build(folder)`` by the first process to ask for it. A build
    that raises leaves no folder behind, so the next process to ask tries again (and fails the same way)."""
    root = run_dir()
    target, done = root / name, root / f"{name}.done"  # the mark beside the folder: it holds only the build
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes; blocks while another worker builds
        if done.exists():
            return target
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir()
        try:
            build(target)
        except BaseException:
            shutil.rmtree(target, ignore_errors=True)
            raise
        done.touch()
    return target
