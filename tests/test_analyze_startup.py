"""What ``analyze`` costs before and around its stages: no progress-bar library when no bar is drawn, no
child process to find the C library."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fleet_support import csv_log_bytes


def test_quiet_analyze_does_not_import_tqdm(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_bytes(csv_log_bytes(seed=1))
    code = ("import sys; from fto_fmi.cli import main; "
            f"rc = main(['analyze', {str(log)!r}, '--observer', 'fto', '--out', {str(tmp_path / 'out')!r}, "
            "'--no-plots', '--no-overlay', '-q']); "
            "print(rc, 'tqdm' in sys.modules)")
    # faulthandler: a fatal signal in the child shows every thread's stack in the failure message
    done = subprocess.run([sys.executable, "-X", "faulthandler", "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert (done.returncode, done.stdout.split()) == (0, ["0", "False"]), done.stdout + done.stderr
    assert (tmp_path / "out" / "log" / "summary.json").is_file()


def test_the_allocator_is_set_without_a_child_process(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from fto_fmi.analysis.memory import return_freed_memory

    if not (os.confstr("CS_GNU_LIBC_VERSION") if hasattr(os, "confstr") else None):
        pytest.skip("not glibc: return_freed_memory is a no-op there")

    def no_child(*args: object, **kwargs: object) -> None:
        raise AssertionError("a child process was started")

    monkeypatch.setattr(subprocess.Popen, "__init__", no_child)
    monkeypatch.setattr(os, "popen", no_child)
    assert return_freed_memory() is True
