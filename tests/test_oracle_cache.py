"""tests/oracle_cache.py: a kept Python-plant run is reused only while the module's text, the test's parts and
the sources stay the same; anything else runs the plant again."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import oracle_cache
import pytest
import run_cache


@pytest.fixture
def module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(run_cache.BUILD_ENV, str(tmp_path / "builds"))
    monkeypatch.delenv(oracle_cache.NO_CACHE_ENV, raising=False)
    path = tmp_path / "test_some_oracle.py"
    path.write_text("SCENARIO = 1\n")
    return path


def test_a_kept_run_is_reused_and_equal(module: Path) -> None:
    calls = []

    def make() -> dict[str, np.ndarray]:
        calls.append(1)
        return {"q": np.arange(5.0) / 3}

    a = oracle_cache.kept_run(str(module), "v", ["seed 0"], make)
    b = oracle_cache.kept_run(str(module), "v", ["seed 0"], make)
    assert len(calls) == 1 and np.array_equal(a["q"], b["q"]) and np.array_equal(a["q"], np.arange(5.0) / 3)


def test_other_parts_an_edited_module_or_the_switch_run_the_plant_again(module: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def make() -> int:
        calls.append(1)
        return len(calls)

    assert oracle_cache.kept_run(str(module), "v", ["seed 0"], make) == 1
    assert oracle_cache.kept_run(str(module), "v", ["seed 1"], make) == 2   # another seed
    module.write_text("SCENARIO = 2\n")
    assert oracle_cache.kept_run(str(module), "v", ["seed 1"], make) == 3   # the test's scenario changed
    assert oracle_cache.kept_run(str(module), "v", ["seed 1"], make) == 3   # kept again
    other = "AVX512F" if os.environ.get("NPY_DISABLE_CPU_FEATURES") == "X86_V3" else "X86_V3"
    monkeypatch.setenv("NPY_DISABLE_CPU_FEATURES", other)
    assert oracle_cache.kept_run(str(module), "v", ["seed 1"], make) == 4   # other NumPy kernels
    monkeypatch.setenv(oracle_cache.NO_CACHE_ENV, "1")
    assert oracle_cache.kept_run(str(module), "v", ["seed 1"], make) == 5   # never kept
    assert oracle_cache.kept_run(str(module), "v", ["seed 1"], make) == 6


def test_each_numpy_kernel_setting_keeps_its_own_run(module: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """.ci/run's two passes (default kernels, then NPY_DISABLE_CPU_FEATURES=X86_V3) each make their runs once;
    the next run under either setting reuses its own instead of the other's having replaced it."""
    calls = []

    def make() -> str:
        calls.append(1)
        return f"{os.environ.get('NPY_DISABLE_CPU_FEATURES', '')}#{len(calls)}"

    for setting in ("", "X86_V3", "", "X86_V3", "AVX512F, AVX2"):
        monkeypatch.setenv("NPY_DISABLE_CPU_FEATURES", setting)
        got = oracle_cache.kept_run(str(module), "v", ["seed 0"], make)
        assert got.split("#")[0] == setting  # never the other setting's run
    assert len(calls) == 3  # one per setting
    builds = sorted(p.name.rsplit("-", 1)[0] for p in (module.parent / "builds").iterdir() if p.is_dir())
    assert builds == ["oracle-test_some_oracle-v-npy_AVX512F_AVX2", "oracle-test_some_oracle-v-npy_X86_V3",
                      "oracle-test_some_oracle-v-npy_default"]
