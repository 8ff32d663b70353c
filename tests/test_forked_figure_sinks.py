"""Each figure sink in a child of its own (fto_fmi.analysis.forked_sinks): the overview and the joint
figures draw side by side in two processes, their files come back in the order given, and a child's error
is raised in the parent once every child has ended."""

from __future__ import annotations

import os
import time
from pathlib import Path
from types import ModuleType

import pytest

from fto_fmi.analysis import forked_sinks


def _sink(name: str, write) -> ModuleType:  # noqa: ANN001
    module = ModuleType(f"fto_fmi.analysis.sinks.{name}")
    module.write = write  # type: ignore[attr-defined]
    return module


def test_each_figure_sink_runs_in_a_child_of_its_own_at_the_same_time(tmp_path: Path) -> None:
    def write(analysis, folder: Path, job) -> list[str]:  # noqa: ANN001
        start = time.monotonic()
        (folder / f"{os.getpid()}.start").write_text(str(start))
        deadline = start + 5.0
        while len(list(folder.glob("*.start"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)  # both children are running at once, or the wait ends after 5 s
        return [str(os.getpid()), str(len(list(folder.glob("*.start"))))]

    if not forked_sinks.can_fork():
        pytest.skip("no fork here (threads running or no os.fork)")
    call = forked_sinks.start([_sink("overview", write), _sink("plots", write)], None, tmp_path, None)
    (pid_a, seen_a), (pid_b, seen_b) = call.result()
    assert len({pid_a, pid_b, str(os.getpid())}) == 3
    assert seen_a == seen_b == "2"


def test_an_error_in_one_child_is_raised_after_the_other_ended(tmp_path: Path) -> None:
    def fails(analysis, folder: Path, job) -> list[str]:  # noqa: ANN001
        raise ValueError("overview: no")

    def writes(analysis, folder: Path, job) -> list[str]:  # noqa: ANN001
        time.sleep(0.2)
        (folder / "joint1.png").write_bytes(b"x")
        return ["joint1.png"]

    if not forked_sinks.can_fork():
        pytest.skip("no fork here (threads running or no os.fork)")
    call = forked_sinks.start([_sink("overview", fails), _sink("plots", writes)], None, tmp_path, None)
    with pytest.raises(ValueError, match="overview: no"):
        call.result()
    assert (tmp_path / "joint1.png").read_bytes() == b"x"  # the other child ran to its end first
