"""Artefacts made once per test run and shared by every pytest-xdist worker (e.g. the Panda's FMUs), and
compiled artefacts kept between runs, keyed by the hash of what they are built from.

The controlling pytest process makes one folder for the run (:func:`start_run`, called by conftest's
``pytest_configure``) and hands it to its workers in the environment; :func:`made_once` builds an artefact
into a sub-folder of it under an exclusive file lock, so the first worker that needs it builds it and the
others wait for it and reuse it. Without xdist the one process is its own controller. The folder is removed
when the controlling process ends (:func:`end_run`).

:func:`built_once` keeps a compiled artefact (an FMU, a sanitizer build) in a folder that outlives the run
(pytest's cache folder, ``.pytest_cache/d/fto-builds``, named to workers in the environment by conftest; the
run's folder when there is none), under a name carrying the SHA-256 of everything it is built from: the
project's sources (:func:`source_key`: the package's Python and data files, the C sources, tools/, the tests'
C files), the build's own description (flags, model) and the C compiler's version. A run with the same
inputs reuses the artefact — the same sources, flags and compiler make the same build — and any change to
them builds anew (the stale entry of that name is removed). A build is made in a temporary folder and renamed
into place when complete, so a failed or interrupted build leaves nothing to reuse.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterable
from functools import lru_cache
from pathlib import Path

ENV = "FTO_TESTS_RUN_DIR"
#: the folder of :func:`built_once` (set by conftest to pytest's cache folder)
BUILD_ENV = "FTO_TESTS_BUILD_CACHE"
ROOT = Path(__file__).resolve().parents[1]
#: what the project's builds are made from (relative to the repository), hashed by :func:`source_key`
SOURCE_GLOBS = ("fto_fmi/**/*.py", "fto_fmi/data/*", "fmu/src/*", "tools/*.py", "tools/*.c", "tests/*.c",
                "pyproject.toml", "setup.py")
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


@lru_cache(maxsize=1)
def source_key() -> str:
    """SHA-256 (hex) of the project's sources (:data:`SOURCE_GLOBS`: names and contents), the C compiler's
    version (``$CC`` or gcc) and the installed versions of the packages a build reads (pinocchio and
    example-robot-data: the robot tables; fmpy)."""
    from importlib import metadata

    h = hashlib.sha256()
    files = sorted({p for g in SOURCE_GLOBS for p in ROOT.glob(g) if p.is_file() and "__pycache__" not in p.parts})
    for path in files:
        h.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes() + b"\0")
    cc = os.environ.get("CC", "gcc")
    try:
        h.update(subprocess.run([cc, "--version"], capture_output=True, timeout=60, check=False).stdout)
    except (OSError, subprocess.TimeoutExpired):
        h.update(b"no compiler")
    for dist in ("pin", "example-robot-data", "fmpy", "numpy"):
        try:
            h.update(f"{dist}={metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist}=none".encode())
    return h.hexdigest()


def build_dir() -> Path:
    """The folder that keeps :func:`built_once`'s artefacts between runs (the run's folder without one)."""
    d = os.environ.get(BUILD_ENV)
    if d:
        Path(d).mkdir(parents=True, exist_ok=True)
        return Path(d)
    return run_dir()


def built_once(name: str, description: Iterable[str], build: Callable[[Path], None]) -> Path:
    """The folder of artefact ``name`` built by ``build(folder)`` from the project's sources and
    ``description`` (what else decides the build: flags, model, version), reused across runs while neither
    changes. Concurrent asks (xdist workers) build it once: the others wait for the lock and reuse it."""
    h = hashlib.sha256(source_key().encode())
    for part in description:
        h.update(part.encode() + b"\0")
    root = build_dir()
    target = root / f"{name}-{h.hexdigest()[:20]}"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if target.is_dir():
            return target
        for stale in root.glob(f"{name}-{'?' * 20}"):  # an earlier build of other sources: never used again
            shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
        try:
            build(tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        os.replace(tmp, target)
    return target
