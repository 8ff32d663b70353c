"""Each figure sink in a child of its own (fto_fmi.analysis.forked_sinks): the overview and the joint
figures draw side by side in two processes, their files come back in the order given, and a child's error
is raised in the parent once every child has ended. Each scenario runs in a fresh interpreter: forking is
refused in a process with threads, which a pytest worker may have from earlier tests."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import pytest

from fto_fmi.analysis import forked_sinks


def _sink(name: str, write) -> ModuleType:  # noqa: ANN001
    module = ModuleType(f"fto_fmi.analysis.sinks.{name}")
    module.write = write  # type: ignore[attr-defined]
    return module


def _in_a_fresh_process(scenario: str, folder: Path) -> None:
    """Run ``scenario(folder)`` of this module in a new interpreter (single-threaded: it may fork)."""
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from pathlib import Path; "
            f"import test_forked_figure_sinks as t; t.{scenario}(Path({str(folder)!r}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def each_sink_in_a_child_at_the_same_time(tmp_path: Path) -> None:
    def write(analysis, folder: Path, job) -> list[str]:  # noqa: ANN001
        start = time.monotonic()
        (folder / f"{os.getpid()}.start").write_text(str(start))
        deadline = start + 5.0
        while len(list(folder.glob("*.start"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)  # both children are running at once, or the wait ends after 5 s
        return [str(os.getpid()), str(len(list(folder.glob("*.start"))))]

    assert forked_sinks.can_fork(), "a fresh interpreter on this OS can fork"
    call = forked_sinks.start([_sink("overview", write), _sink("plots", write)], None, tmp_path, None)
    (pid_a, seen_a), (pid_b, seen_b) = call.result()
    assert len({pid_a, pid_b, str(os.getpid())}) == 3
    assert seen_a == seen_b == "2"


def an_error_raised_after_the_other_child_ended(tmp_path: Path) -> None:
    def fails(analysis, folder: Path, job) -> list[str]:  # noqa: ANN001
        raise ValueError("overview: no")

    def writes(analysis, folder: Path, job) -> list[str]:  # noqa: ANN001
        time.sleep(0.2)
        (folder / "joint1.png").write_bytes(b"x")
        return ["joint1.png"]

    assert forked_sinks.can_fork(), "a fresh interpreter on this OS can fork"
    call = forked_sinks.start([_sink("overview", fails), _sink("plots", writes)], None, tmp_path, None)
    with pytest.raises(ValueError, match="overview: no"):
        call.result()
    assert (tmp_path / "joint1.png").read_bytes() == b"x"  # the other child ran to its end first


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this OS")
def test_each_figure_sink_runs_in_a_child_of_its_own_at_the_same_time(tmp_path: Path) -> None:
    _in_a_fresh_process("each_sink_in_a_child_at_the_same_time", tmp_path)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this OS")
def test_an_error_in_one_child_is_raised_after_the_other_ended(tmp_path: Path) -> None:
    _in_a_fresh_process("an_error_raised_after_the_other_child_ended", tmp_path)
