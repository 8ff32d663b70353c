"""A C compiler front for the test run (``$CC`` of the builds the tests make): compiles each C file of a
compile-and-link command on its own, keeps the object under the SHA-256 of what decides it, and links.

The FMU builds the tests make (``fmu build``, the Panda's FMUs, the sanitizer builds, ``sources/`` rebuilt)
compile the same translation units again and again — ``fto_core.c``, ``fto_arm.c``, ``model_common.c`` … once
per model and FMI version — and each compile of the core costs ~1 s of CPU. ``gcc a.c b.c -o x`` is the same
as compiling ``a.c`` and ``b.c`` to objects and linking them, so an object is reused whenever it would come out
the same: the key is the real compiler's ``--version``, the compile options (the preprocessor-only ones, ``-I``,
``-D``, ``-U``, are left out: their effect is in the next part) and the preprocessed text of the file (``-E -P``
with every option of the command). A changed source, header, define, flag or compiler is a new key; the
compile runs with the command's own options (``-Werror`` included), so a failing compile fails as before and
nothing failed is kept. Anything that is not a plain compile-and-link of ``.c`` files (``--version``,
``-print-file-name``, ``-c``, ``-E``, options with a separate argument, response files) runs the real compiler
unchanged.

Run as ``python cc_cache.py ARGS…`` by the shim conftest writes (:func:`write_shim`); the real compiler is
``$FTO_TESTS_REAL_CC`` and the objects live in ``$FTO_TESTS_CC_OBJECTS`` (pytest's cache folder, so they
outlive the run). Standard library only: it starts in milliseconds.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REAL_ENV = "FTO_TESTS_REAL_CC"
OBJECTS_ENV = "FTO_TESTS_CC_OBJECTS"
#: options that take their value as the next argument: such a command runs the real compiler unchanged
_SEPARATE_VALUE = {"-I", "-D", "-U", "-include", "-imacros", "-x", "-L", "-l", "-isystem", "-iquote",
                   "-idirafter", "-MF", "-MT", "-MQ", "-Xlinker", "-Xassembler", "-Xpreprocessor", "-T", "-u",
                   "-z", "-e", "--param", "-aux-info", "-specs", "-B", "-wrapper"}
#: a command with one of these is not a compile-and-link: the real compiler runs it as it is
_NOT_A_BUILD = {"-c", "-E", "-S", "-M", "-MM", "-v", "-###", "--version", "--help", "-dumpversion",
                "-dumpmachine", "-"}
_LINK_ONLY_PREFIXES = ("-l", "-L", "-Wl,")
_LINK_ONLY = {"-shared", "-static", "-pie", "-no-pie", "-rdynamic", "-nostdlib", "-s"}
_PREPROCESSOR_ONLY_PREFIXES = ("-I", "-D", "-U")


def write_shim(folder: Path, python: str = sys.executable) -> Path:
    """An executable ``cc`` in ``folder`` that runs this module with ``python``; its path."""
    shim = folder / "cc"
    shim.write_text(f'#!/bin/sh\nexec "{python}" -I "{Path(__file__).resolve()}" "$@"\n')
    shim.chmod(0o755)
    return shim


def _plan(args: list[str]) -> tuple[list[int], int] | None:
    """(indices of the .c sources, index of the ``-o`` value) of a compile-and-link command, else None."""
    if any(a in _NOT_A_BUILD or a in _SEPARATE_VALUE or a.startswith(("@", "-print", "-fdump", "-save-temps"))
           for a in args):
        return None
    out = None
    sources = []
    skip = False
    for i, a in enumerate(args):
        if skip:
            skip = False
            continue
        if a == "-o":
            if i + 1 >= len(args):
                return None
            out, skip = i + 1, True
        elif a.startswith("-o"):
            return None
        elif not a.startswith("-") and a.endswith(".c") and Path(a).is_file():
            sources.append(i)
    if out is None or not sources:
        return None
    return sources, out


def _compile_options(args: list[str], sources: list[int], out: int) -> list[str]:
    """The command's options for compiling one of its files (no inputs, no output, no link-only options)."""
    drop = set(sources) | {out, out - 1}
    return [a for i, a in enumerate(args) if i not in drop and not a.startswith(_LINK_ONLY_PREFIXES)
            and a not in _LINK_ONLY and a.startswith("-")]


def _version(cc: str) -> bytes:
    return subprocess.run([cc, "--version"], capture_output=True, check=True).stdout


def _object(cc: str, version: bytes, options: list[str], source: str, store: Path) -> Path | int:
    """The object of ``source`` (cached, or compiled now and kept); the compiler's exit code if it failed."""
    pre = subprocess.run([cc, *options, "-E", "-P", source], capture_output=True, check=False)
    if pre.returncode != 0:
        sys.stderr.buffer.write(pre.stderr)
        return pre.returncode
    h = hashlib.sha256(version)
    for opt in options:
        if not opt.startswith(_PREPROCESSOR_ONLY_PREFIXES):
            h.update(opt.encode() + b"\0")
    h.update(b"\1" + pre.stdout)
    key = h.hexdigest()[:40]
    target = store / f"{key}.o"
    if target.is_file():
        return target
    # one compile per key: a build on another xdist worker that needs the same unit waits for it
    with open(store / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if target.is_file():
            return target
        fd, tmp = tempfile.mkstemp(prefix=".cc-", suffix=".o", dir=store)
        os.close(fd)
        try:
            rc = subprocess.run([cc, *options, "-c", source, "-o", tmp], check=False).returncode
            if rc != 0:
                return rc
            os.replace(tmp, target)  # complete or absent: never a half-written object under the key
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return target


def main(argv: list[str]) -> int:
    cc = os.environ.get(REAL_ENV) or "gcc"
    store = os.environ.get(OBJECTS_ENV)
    plan = _plan(argv)
    if plan is None or not store:
        os.execvp(cc, [cc, *argv])
    assert plan is not None and store is not None
    sources, out = plan
    folder = Path(store)
    folder.mkdir(parents=True, exist_ok=True)
    options = _compile_options(argv, sources, out)
    version = _version(cc)
    link = list(argv)
    for i in sources:
        obj = _object(cc, version, options, argv[i], folder)
        if isinstance(obj, int):
            return obj
        link[i] = str(obj)
    return subprocess.run([cc, *link], check=False).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
