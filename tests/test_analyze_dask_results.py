"""How :func:`fto_fmi.analysis.distributed.run_on_dask` turns the cluster's answers into outcomes: a finished
log's outcome as the worker returned it, a task that raised (on every try) as the log's one-line error —
on an in-process cluster (threads, no worker processes: fast to start), whose workers run this module's
code, so a task can be made to fail."""

from __future__ import annotations

from pathlib import Path

import pytest
from fleet_support import csv_log_bytes

from fto_fmi.analysis import AnalyzeOptions
from fto_fmi.analysis import distributed as dist
from fto_fmi.analysis.batch import LogOutcome, LogTask
from fto_fmi.analysis.store import OutputRoot

distributed = pytest.importorskip("distributed")


def test_finished_and_failed_tasks_become_outcomes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    logs = []
    for k in range(3):
        log = tmp_path / f"log{k}.csv"
        log.write_bytes(csv_log_bytes(seed=k))
        logs.append(log)
    out = tmp_path / "out"
    real = dist.run_payload_task

    def flaky(task: LogTask, payload: bytes | None) -> LogOutcome:
        if task.name == "log1":
            raise RuntimeError("disk on fire")
        return real(task, payload)

    monkeypatch.setattr(dist, "run_payload_task", flaky)
    tasks = [LogTask(str(p), str(out), p.stem, AnalyzeOptions(observers=("FTO",), plots=False)) for p in logs]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0") as cluster:
        outcomes = {o.name: o for o in dist.run_on_dask(tasks, OutputRoot(out), scheduler=cluster.scheduler_address)}
    assert sorted(outcomes) == ["log0", "log1", "log2"]
    assert outcomes["log1"].summary is None
    assert outcomes["log1"].error == f"{logs[1]}: RuntimeError: disk on fire"
    for name in ("log0", "log2"):
        assert outcomes[name].error is None and outcomes[name].summary is not None
        assert outcomes[name].summary.name == name
        assert (out / name / "summary.json").is_file()


def test_a_client_this_process_holds_for_the_scheduler_is_used_and_left_open(tmp_path: Path) -> None:
    log = tmp_path / "log0.csv"
    log.write_bytes(csv_log_bytes(seed=0))
    task = LogTask(str(log), str(tmp_path / "out"), "log0", AnalyzeOptions(observers=("FTO",), plots=False))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        address = cluster.scheduler_address
        client, local, owned = dist._client(address, None)  # none held yet: a connection of its own
        assert owned and local is None and client is not None
        client.close()
        with distributed.Client(address) as held:
            assert dist._client(address, None) == (held, None, False)
            (outcome,) = dist.run_on_dask([task], OutputRoot(tmp_path / "out"), scheduler=address)
            assert outcome.error is None and outcome.summary is not None
            assert held.status == "running"  # not closed by the batch
            with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                                          dashboard_address="127.0.0.1:0") as other:  # held is not other's client
                assert dist.running_client(other.scheduler_address) is None


def test_a_memory_logs_copy_lives_in_the_workers_folder_and_goes_with_the_log(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A ``memory://`` log's bytes are analysed from a copy in the worker's own Dask folder (which Dask clears
    when a worker killed mid-log is replaced), not in the system's temporary folder, and removed after."""
    seen: list[Path] = []

    def analyze_log(path: str, *args: object, **kwargs: object) -> None:
        seen.append(Path(path))
        assert Path(path).read_bytes() == csv_log_bytes(seed=3)
        raise dist.FtoError("stop here")

    monkeypatch.setattr(dist, "analyze_log", analyze_log)
    task = LogTask("memory://fleet/log3.csv", str(tmp_path / "out"), "log3", AnalyzeOptions(plots=False))
    scratch = tmp_path / "scratch"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  local_directory=str(scratch)) as cluster, distributed.Client(cluster) as client:
        outcome = client.submit(dist.run_payload_task, task, csv_log_bytes(seed=3)).result(timeout=60)
    assert outcome.error == "stop here"
    assert len(seen) == 1 and seen[0].name == "log3.csv"
    assert seen[0].is_relative_to(scratch), (seen[0], scratch)
    assert not seen[0].parent.exists()
    # outside a worker: the system's temporary folder
    dist.run_payload_task(task, csv_log_bytes(seed=3))
    assert not seen[1].is_relative_to(scratch) and not seen[1].parent.exists()
