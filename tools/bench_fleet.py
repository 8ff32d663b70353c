"""Benchmark: 40 logs analysed with ``--jobs 1`` (this process) and on a 2-worker local Dask cluster in the
same run; goal: speed-up >= 1.7x on 2 cores.

1. Makes one log (not timed) with ``tools/make_sample_logs.py --samples N`` (the paper motion at 1 kHz,
   JointState + ground truth) and copies it to ``--logs`` names (the same bytes: a fleet of equal logs).
2. Analyses one copy here first (not timed: imports and caches warm, as in a long-running process).
3. Starts a local cluster of ``--workers`` processes (one thread each, 127.0.0.1, as ``--workers`` does;
   timed apart) and warms every worker as step 2 warmed this process (one log analysed on each: imports,
   first-call costs; timed apart).
4. Times :func:`fto_fmi.analysis.analyze_logs` with ``jobs=1`` and on the cluster (``scheduler=``) in
   ``--rounds`` turns, each side on the same slice of the logs per turn, which side goes first
   alternating: on a shared machine a burst of other work then falls on both sides alike instead of on
   whichever ran during it (the idle cluster, ~2 % of a core, is up during the ``--jobs 1`` turns too).
   The speed-up is the ratio of the summed walls, also printed with the cluster's start and the warm-up
   counted (what a one-off ``--workers`` run of these logs pays).
5. Prints the walls, the CPU time (user + sys) of this process and of the workers, the CPU per log both
   ways and their ratio (the Dask side's overhead, which the load does not blur), the ``--jobs 1`` side's
   CPU by thread (the threads a log spreads over in one process: what its cores beyond one come from),
   logs/s and the load average before and after (other work on the machine's cores lowers the speed-up).
   The last line is one JSON object.

    .venv/bin/python tools/bench_fleet.py [--logs 40] [--samples 20000] [--workers 2] [--rounds 4] [--plots]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import tempfile
import threading
import time
from pathlib import Path

from bench_logs import make_sample_log

ROOT = Path(__file__).resolve().parents[1]
GOAL_SPEEDUP = 1.7


def _cpu() -> float:
    """CPU seconds (user + sys) of this process so far (on a worker: of that worker)."""
    t = os.times()
    return t.user + t.system


class ThreadCpu:
    """CPU seconds (``time.thread_time`` at the end of each thread's run) of the threads this process starts
    while :attr:`on`, summed by name without its number ("fto-sink_0" → "fto-sink"): where the ``--jobs 1``
    side's CPU beyond one core goes (the sinks, the readers' inflate pool, the checksum... in threads)."""

    def __init__(self) -> None:
        self.on = False
        self.by_name: dict[str, float] = {}
        self._lock = threading.Lock()
        self._run = threading.Thread.run
        recorder = self

        def run(thread: threading.Thread) -> None:
            if not recorder.on:
                recorder._run(thread)
                return
            try:
                recorder._run(thread)
            finally:
                name = re.sub(r"([_-]?\d+)+$", "", thread.name) or "thread"
                with recorder._lock:
                    recorder.by_name[name] = recorder.by_name.get(name, 0.0) + time.thread_time()

        threading.Thread.run = run  # type: ignore[method-assign]

    def close(self) -> None:
        """Stop recording new threads."""
        threading.Thread.run = self._run  # type: ignore[method-assign]


def _warm_worker(log: str, out: str, options: object) -> None:
    """On a worker: analyse one log into a folder of its own (imports and first-call costs paid)."""
    from fto_fmi.analysis import analyze_logs

    analyze_logs([log], Path(out) / f"w{os.getpid()}", options)  # type: ignore[arg-type]


def main(argv: list[str] | None = None) -> int:
    """Make the logs, run both sides, print the ratio and the JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=40, help="logs in the batch")
    ap.add_argument("--samples", type=int, default=20_000, help="samples per log")
    ap.add_argument("--workers", type=int, default=2, help="Dask worker processes")
    ap.add_argument("--plots", action="store_true", help="also write the per-joint PNGs")
    ap.add_argument("--rounds", type=int, default=4,
                    help="both sides take turns on this many equal slices of the logs")
    args = ap.parse_args(argv)
    if args.logs < 2 or args.samples < 1000 or args.workers < 1 or not 1 <= args.rounds <= args.logs:
        ap.error("need --logs >= 2, --samples >= 1000, --workers >= 1, 1 <= --rounds <= --logs")
    from dask.distributed import Client

    from fto_fmi.analysis import AnalyzeOptions, analyze_logs
    from fto_fmi.analysis.distributed import local_cluster
    from fto_fmi.analysis.memory import return_freed_memory

    work = Path(tempfile.mkdtemp(prefix="bench_fleet."))
    try:
        one = work / "log.mcap"
        make_sample_log(args.samples, one)
        (work / "in").mkdir()
        paths = []
        for k in range(args.logs):
            p = work / "in" / f"robot-{k % 4}-log{k:03d}.mcap"
            shutil.copyfile(one, p)
            paths.append(str(p))
        opts = AnalyzeOptions(plots=args.plots)
        return_freed_memory()  # the allocator as `analyze` and the local cluster's workers set it
        analyze_logs(paths[:1], work / "warm", opts)
        load_before = os.getloadavg()
        t = time.perf_counter()
        cluster = local_cluster(args.workers)  # what --workers starts
        client = Client(cluster)
        start_s = time.perf_counter() - t
        wall_serial = cpu_serial = wall_dask = cpu_here = cpu_dask = 0.0
        failed: list[object] = []
        done = 0
        threads = ThreadCpu()
        try:
            t = time.perf_counter()
            client.run(_warm_worker, str(one), str(work / "warm-workers"), opts)
            warm_s = time.perf_counter() - t
            for r in range(args.rounds):  # both sides in turns on equal slices: a burst of load hits both
                part = paths[r::args.rounds]
                for side in (("jobs1", "dask") if r % 2 == 0 else ("dask", "jobs1")):
                    if side == "jobs1":
                        t, c = time.perf_counter(), _cpu()
                        threads.on = True
                        serial = analyze_logs(part, work / f"jobs1-{r}", opts, jobs=1)
                        threads.on = False
                        wall_serial += time.perf_counter() - t
                        cpu_serial += _cpu() - c
                        failed += serial.failed
                    else:
                        cpu0 = client.run(_cpu)
                        t, c = time.perf_counter(), _cpu()
                        dask = analyze_logs(part, work / f"dask-{r}", opts, scheduler=cluster.scheduler_address)
                        wall_dask += time.perf_counter() - t
                        cpu_here += _cpu() - c  # here: the scheduler, the client
                        cpu_dask += sum(client.run(_cpu).values()) - sum(cpu0.values())
                        failed += dask.failed
                        done += len(dask.logs)
        finally:
            threads.close()
            client.close()
            cluster.close()
        load_after = os.getloadavg()
        if failed or done != args.logs:
            raise SystemExit(f"bench_fleet: failures: {failed}")
        speedup = wall_serial / wall_dask
        cold = wall_serial / (start_s + warm_s + wall_dask)
        print(f"{args.logs} logs of {args.samples} samples (every output{'' if args.plots else ' but plots'}): "
              f"--jobs 1 {wall_serial:.2f} s ({args.logs / wall_serial:.2f} logs/s, CPU {cpu_serial:.2f} s), "
              f"{args.workers} Dask workers {wall_dask:.2f} s ({args.logs / wall_dask:.2f} logs/s, workers' CPU "
              f"{cpu_dask:.2f} s, this process with the scheduler {cpu_here:.2f} s); speed-up {speedup:.2f}x "
              f"(goal {GOAL_SPEEDUP}x, ratio {speedup / GOAL_SPEEDUP:.2f})")
        cpu_dask_total = cpu_dask + cpu_here
        print(f"  CPU per log: --jobs 1 {cpu_serial / args.logs:.3f} s, Dask {cpu_dask_total / args.logs:.3f} s "
              f"(workers, scheduler and client; ratio {cpu_dask_total / cpu_serial:.2f}): what the workers' "
              "parallelism has to pay for, whatever the load")
        in_threads = sum(threads.by_name.values())
        by_thread = {"main": cpu_serial - in_threads,
                     **dict(sorted(threads.by_name.items(), key=lambda kv: -kv[1]))}
        print(f"  --jobs 1 CPU by thread: {', '.join(f'{k} {v:.2f} s' for k, v in by_thread.items())} (main: the "
              f"log's own thread, with the idle cluster's scheduler): {in_threads:.2f} of {cpu_serial:.2f} CPU-s "
              f"in threads, {cpu_serial / wall_serial:.2f} cores busy on average")
        print(f"  cluster start {start_s:.2f} s, warm-up (one log per worker) {warm_s:.2f} s; counting both "
              f"the speed-up is {cold:.2f}x; load average {load_before[0]:.2f} before, {load_after[0]:.2f} "
              f"after on {os.cpu_count()} CPUs")
        print(json.dumps({"bench": "fleet", "logs": args.logs, "samples_per_log": args.samples,
                          "workers": args.workers, "rounds": args.rounds, "plots": args.plots,
                          "jobs1_s": round(wall_serial, 3),
                          "jobs1_cpu_s": round(cpu_serial, 3), "dask_s": round(wall_dask, 3),
                          "dask_workers_cpu_s": round(cpu_dask, 3), "dask_scheduler_process_cpu_s": round(cpu_here, 3),
                          "cpu_per_log_jobs1_s": round(cpu_serial / args.logs, 4),
                          "cpu_per_log_dask_s": round(cpu_dask_total / args.logs, 4),
                          "dask_to_jobs1_cpu_ratio": round(cpu_dask_total / cpu_serial, 3),
                          "cluster_start_s": round(start_s, 3),
                          "warm_up_s": round(warm_s, 3), "speedup": round(speedup, 3),
                          "speedup_with_start_and_warm_up": round(cold, 3), "goal_speedup": GOAL_SPEEDUP,
                          "speedup_ratio_to_goal": round(speedup / GOAL_SPEEDUP, 3),
                          "jobs1_logs_per_s": round(args.logs / wall_serial, 3),
                          "dask_logs_per_s": round(args.logs / wall_dask, 3),
                          "jobs1_cpu_by_thread_s": {k: round(v, 3) for k, v in by_thread.items()},
                          "cpus": os.cpu_count(),
                          "load_1min_before": round(load_before[0], 2), "load_1min_after": round(load_after[0], 2)}))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
