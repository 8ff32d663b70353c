"""A call in a forked child (fto_fmi.forked_call, reproduce's figures drawn while the seeds simulate): its
result and its exception come back whole, a cancelled child is gone, and with another thread running the call
runs in this process instead."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fto_fmi.errors import ParameterError
from fto_fmi.forked_call import can_fork, start

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def case_the_child_returns_its_result_and_runs_in_another_process() -> None:
    big = np.arange(300_000, dtype=float)  # shared copy-on-write, the result comes back through the pipe
    call = start(lambda: (os.getpid(), big * 2))
    assert call.pid is not None
    pid, doubled = call.result()
    assert pid != os.getpid() and call.pid is None
    np.testing.assert_array_equal(doubled, big * 2)


def case_the_child_s_exception_is_raised_in_the_parent() -> None:
    def fail() -> None:
        raise ParameterError("plot format 'bmp': choose from png, svg, pdf")

    with pytest.raises(ParameterError, match="^plot format 'bmp': choose from png, svg, pdf$"):
        start(fail).result()


def case_a_child_that_dies_without_a_result_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="ended with status 3 and no result"):
        start(lambda: os._exit(3)).result()


def case_cancel_unwinds_the_child_whatever_sigterm_handler_the_parent_has(tmp_path: Path) -> None:
    """The child's ``finally`` runs (SIGTERM became KeyboardInterrupt, not a kill) even when the parent's
    SIGTERM handler only sets a flag (as ``sim-arm``'s does), and the child is reaped."""
    started, unwound = tmp_path / "started", tmp_path / "unwound"

    def wait_forever() -> None:
        try:
            started.touch()
            while True:
                time.sleep(0.05)
        finally:
            unwound.touch()

    previous = signal.signal(signal.SIGTERM, lambda signum, frame: None)
    try:
        call = start(wait_forever)
        for _ in range(2000):  # until the child runs (bounded: 100 s)
            if started.exists():
                break
            time.sleep(0.05)
        pid = call.pid
        assert pid is not None and started.exists()
        call.cancel()
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert unwound.exists()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no such child any more


CASES = ("the_child_returns_its_result_and_runs_in_another_process", "the_child_s_exception_is_raised_in_the_parent",
         "a_child_that_dies_without_a_result_is_an_error",
         "cancel_unwinds_the_child_whatever_sigterm_handler_the_parent_has")


@pytest.mark.parametrize("case", CASES)
def test_forked_call_in_a_single_threaded_process(case: str, tmp_path: Path) -> None:
    """Each case in a fresh interpreter: a test worker may still run threads of earlier tests, and with
    another thread alive nothing is forked (the last test)."""
    code = ("import sys, pathlib; sys.path.insert(0, sys.argv[1]); import test_forked_call as t; "
            "f = getattr(t, 'case_' + sys.argv[2]); "
            "f(pathlib.Path(sys.argv[3])) if f.__code__.co_argcount else f(); print('case ok')")
    proc = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent), case, str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("case ok"), proc.stdout + proc.stderr


def test_with_another_thread_running_the_call_runs_here_when_asked() -> None:
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, args=(10,))
    other.start()
    try:
        assert not can_fork()
        call = start(os.getpid)
        assert call.pid is None and call.result() == os.getpid()
    finally:
        stop.set()
        other.join()
