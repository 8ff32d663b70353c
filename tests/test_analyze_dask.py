"""``analyze`` on a real ``dask.distributed`` cluster on 127.0.0.1: a scheduler and 2 worker processes
(started as the ``dask scheduler`` / ``dask worker`` programs, no nanny, so a killed worker stays dead),
20 logs in this process's ``memory://``, one worker killed (SIGKILL) while it is analysing a log.

What it proves: one task per log on the cluster; the logs a dead worker held are run again on the other
one, and every log ends with complete outputs, once, in the order given; ``memory://`` inputs reach the
workers (their bytes travel with the task, as the workers cannot see this process's memory). What it does
not prove: workers reading object storage themselves (no network here); the outputs go to a local folder
both workers and this process share, as a mounted file system or a bucket would be on a real cluster.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from fleet_support import csv_log_bytes

from fto_fmi.analysis import AnalyzeOptions, LogOutcome, analyze_log, analyze_logs

distributed = pytest.importorskip("distributed")
fsspec = pytest.importorskip("fsspec")
pytest.importorskip("pyarrow")

N_LOGS = 20
START_TIMEOUT = 90.0  # s for the scheduler and the workers to come up on a loaded machine
OPTS = AnalyzeOptions(observers=("FTO", "GMO"), plots=False)


def _spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as fh:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=fh, stderr=subprocess.STDOUT,
                                cwd=log.parent)


def _scheduler_address(sched_file: Path, deadline: float) -> str | None:
    """The address in the scheduler's file once the scheduler has written it whole (it creates the file
    before it writes the JSON), or None at the deadline (time.monotonic())."""
    while time.monotonic() < deadline:
        try:
            return str(json.loads(sched_file.read_text())["address"])
        except (OSError, ValueError, KeyError):
            time.sleep(0.2)
    return None


@pytest.fixture
def cluster(tmp_path: Path):  # noqa: ANN201
    """(scheduler address, {worker address: Popen}) of a scheduler and two single-threaded workers."""
    sched_file = tmp_path / "scheduler.json"
    procs = [_spawn(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp_path / "scheduler.log")]
    try:
        address = _scheduler_address(sched_file, time.monotonic() + START_TIMEOUT)
        assert address, (tmp_path / "scheduler.log").read_text()
        for k in range(2):
            procs.append(_spawn(["distributed.cli.dask_worker", "--scheduler-file", str(sched_file), "--host",
                                 "127.0.0.1", "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", f"w{k}",
                                 "--local-directory", str(tmp_path / "scratch")],
                                tmp_path / f"worker{k}.log"))
        with distributed.Client(address, timeout=START_TIMEOUT) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT)
            pids = client.run(os.getpid)
        by_pid = {p.pid: p for p in procs[1:]}
        yield address, {addr: by_pid[pid] for addr, pid in pids.items()}
    finally:
        # the workers first, while the scheduler is there to see them leave (a worker whose scheduler is gone
        # retries the connection for its 30 s timeout before it exits), then the scheduler
        for group in (procs[1:], procs[:1]):
            for p in group:
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
            for p in group:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=30)


def test_twenty_memory_logs_survive_a_killed_worker(cluster, tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    address, workers = cluster
    fs = fsspec.filesystem("memory")
    paths = []
    for k in range(N_LOGS):
        path = f"/dask-fleet/robot-{k % 4}/log{k:02d}.csv"
        fs.pipe_file(path, csv_log_bytes(k + 1))
        paths.append(f"memory://{path}")
    out = tmp_path / "out"
    killed: dict[str, object] = {}
    done: list[LogOutcome] = []

    def on_done(res: LogOutcome) -> None:
        done.append(res)
        if killed:
            return
        with distributed.Client(address, timeout=30) as mon:
            busy = {w: list(tasks) for w, tasks in mon.processing().items() if tasks}
        victim = next((w for w in busy if w in workers), None)
        if victim is not None:  # a worker in the middle of a log: kill it there
            workers[victim].kill()
            workers[victim].wait(timeout=30)
            killed.update(worker=victim, tasks=busy[victim], after=len(done))

    try:
        combined = analyze_logs(paths, out, OPTS, scheduler=address, on_done=on_done)
    finally:
        for p in paths:
            fs.rm_file(p.removeprefix("memory://"))
    assert killed, "no worker was busy when the first log finished"
    assert killed["tasks"], killed
    assert len(done) == N_LOGS and not combined.failed  # every log once, none lost
    assert [s.log for s in combined.logs] == paths and [s.name for s in combined.logs] == [
        f"log{k:02d}" for k in range(N_LOGS)]
    for s in combined.logs:  # complete: every file its summary lists is there, and nothing else
        folder = out / s.name
        assert sorted(p.name for p in folder.iterdir()) == sorted(s.outputs)
        assert json.loads((folder / "summary.json").read_text()) == s.to_dict()
    fleet = pq.read_table(out / "fleet.parquet").to_pandas()
    assert fleet["log"].nunique() == N_LOGS and len(fleet) == N_LOGS * 2 * 2
    assert sorted(fleet["robot"].unique()) == ["robot-0", "robot-1", "robot-2", "robot-3"]
    # a log analysed on the cluster equals the same bytes analysed here
    local = tmp_path / "log07.csv"
    local.write_bytes(csv_log_bytes(8))
    here = analyze_log(local, tmp_path / "here", "log07", OPTS)
    here_csv = tmp_path / "here" / "log07" / "estimates.csv"
    assert (out / "log07" / "estimates.csv").read_bytes() == here_csv.read_bytes()
    assert replace(here, log=paths[7]).observers == combined.logs[7].observers
