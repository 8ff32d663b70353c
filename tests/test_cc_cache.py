"""The test run's compiler front (tests/cc_cache.py): the same bytes as the compiler alone, each translation
unit compiled once while it stays the same, a changed header or define compiled anew, failures not kept."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import cc_cache
import pytest

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get(cc_cache.REAL_ENV) or "gcc") is None,
                                reason="needs a C compiler")

FLAGS = ["-std=c99", "-O2", "-Wall", "-Werror", "-fPIC", "-shared"]


def _sources(d: Path, scale: str) -> list[Path]:
    (d / "inc").mkdir(parents=True, exist_ok=True)
    (d / "inc" / "k.h").write_text(f"#define SCALE {scale}\n")
    (d / "a.c").write_text('#include "k.h"\ndouble a(double x) { return SCALE * x; }\n')
    (d / "b.c").write_text("double a(double x);\ndouble b(double x) { return a(x) + 1.0; }\n")
    return [d / "a.c", d / "b.c"]


def _run(cmd: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, check=False)


def test_the_shim_links_the_compilers_bytes_and_compiles_a_unit_once(tmp_path: Path) -> None:
    real = os.environ.get(cc_cache.REAL_ENV) or "gcc"
    store = tmp_path / "objects"
    env = dict(os.environ, **{cc_cache.REAL_ENV: real, cc_cache.OBJECTS_ENV: str(store)})
    shim = str(cc_cache.write_shim(tmp_path))
    for k, scale in enumerate(("2.0", "2.0", "3.0")):
        d = tmp_path / f"src{k}"   # another folder each time: the key is the text, not the path
        src = [str(p) for p in _sources(d, scale)]
        inc = f"-I{d / 'inc'}"
        direct, shimmed = tmp_path / f"direct{k}.so", tmp_path / f"shim{k}.so"
        assert _run([real, *FLAGS, inc, *src, "-o", str(direct), "-lm"], env).returncode == 0
        res = _run([shim, *FLAGS, inc, *src, "-o", str(shimmed), "-lm"], env)
        assert res.returncode == 0, res.stderr
        assert shimmed.read_bytes() == direct.read_bytes()
        # a.c and b.c; the same again; then a.c anew (SCALE changed in its header), b.c reused
        assert len(list(store.glob("*.o"))) == (2, 2, 3)[k] and not list(store.glob(".cc-*"))
    assert _run([shim, "--version"], env).stdout == _run([real, "--version"], env).stdout


def test_a_failing_compile_fails_with_the_compilers_message_and_keeps_nothing(tmp_path: Path) -> None:
    store = tmp_path / "objects"
    env = dict(os.environ, **{cc_cache.OBJECTS_ENV: str(store)})
    bad = tmp_path / "bad.c"
    bad.write_text("int f(void) { return missing; }\n")
    res = _run([str(cc_cache.write_shim(tmp_path)), *FLAGS, str(bad), "-o", str(tmp_path / "bad.so")], env)
    assert res.returncode != 0 and "missing" in res.stderr and "undeclared" in res.stderr
    assert not (tmp_path / "bad.so").exists() and list(store.glob("*.o")) == list(store.glob(".cc-*")) == []
