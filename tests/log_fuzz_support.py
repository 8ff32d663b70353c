"""The log fuzzer of ``tests/test_fuzz_logs.py``: seed logs of every format, seeded mutations, and a pool of
worker processes that read each mutant with a time limit.

A mutant passes when reading it (``open_log`` then the plausibility checks, as ``analyze`` and ``info`` do)
ends in samples (finite, within the hard bounds) or in an :class:`~fto_fmi.errors.FtoError` with a
one-line message, the FTO runs over those samples or stops with such an error, and ``info``'s description
of the file succeeds or gives such an error — all within :data:`TIMEOUT` s, without a Python warning and
without a byte on stderr (file descriptor 2). Anything else — another exception, a hang, a warning, a
printout — is a finding.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import random
import re
import tempfile
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "logs"

#: Seconds one read may take before it counts as a hang (generous: the CI machine is shared).
TIMEOUT = 30.0

#: Seconds a worker may take to start and import the readers.
STARTUP = 180.0

#: Lines of the shipped candump log the CAN seeds keep (a prefix: ~330 cycles of the arm's 3 frames).
CAN_LINES = 1000
#: Rows of the shipped CSV the table seeds keep.
TABLE_ROWS = 600


# ------------------------------------------------------------------ seeds

def make_seeds(folder: Path) -> dict[str, Path]:
    """Seed logs, suffix → file: the shipped MCAP whole; prefixes of the shipped CSV and candump logs; and
    the same frames and rows written by independent writers (python-can's ASC/BLF/TRC/CSV writers,
    pyarrow's Parquet writer with unit metadata)."""
    import can
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir(parents=True, exist_ok=True)
    seeds: dict[str, Path] = {".mcap": LOGS / "paper.mcap"}
    lines = (LOGS / "paper.csv").read_text("utf-8").splitlines(keepends=True)
    csv_seed = folder / "seed.csv"
    csv_seed.write_text("".join(lines[: TABLE_ROWS + 1]), "utf-8")
    seeds[".csv"] = csv_seed
    header = [h.strip() for h in lines[0].split(",")]
    rows = [[float(x) for x in ln.split(",")] for ln in lines[1: TABLE_ROWS + 1]]
    fields, arrays = [], []
    for k, h in enumerate(header):
        name, _, unit = h.partition(" [")
        fields.append(pa.field(name, pa.float64(), metadata={"unit": unit.rstrip("]")}))
        arrays.append(pa.array([r[k] for r in rows], pa.float64()))
    parquet_seed = folder / "seed.parquet"
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), parquet_seed)
    seeds[".parquet"] = parquet_seed
    seeds[".raw.mcap"] = write_joint_state_mcap(folder / "seed_raw.mcap", header, rows, raw=True)
    can_lines = (LOGS / "paper.log").read_text("utf-8").splitlines(keepends=True)[:CAN_LINES]
    candump = folder / "seed.log"
    candump.write_text("".join(can_lines), "utf-8")
    seeds[".log"] = candump
    frames = list(can.LogReader(str(candump)))
    writers = {".asc": can.ASCWriter, ".blf": can.BLFWriter, ".trc": can.TRCWriter, ".can.csv": can.CSVWriter}
    for suffix, writer_cls in writers.items():
        path = folder / ("seed_can.csv" if suffix == ".can.csv" else f"seed{suffix}")
        writer = writer_cls(str(path))
        for msg in frames:
            writer.on_message_received(msg)
        writer.stop()
        seeds[suffix] = path
    return seeds


def write_joint_state_mcap(path: Path, header: list[str], rows: list[list[float]], *,
                           description: str | None = None, raw: bool = False) -> Path:
    """A ROS 2 JointState MCAP (CDR) of table rows (``header`` as in ``logs/paper.csv``), by
    ``mcap_ros2``'s writer (not the project's): ``/joint_states``, the reference on
    ``/ground_truth/tau_ext``, ``description`` on ``/robot_description``. ``raw``: no compression, no
    CRCs, small chunks (so mutations reach the messages instead of failing a checksum)."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    rule = "=" * 80 + "\n"
    joint_state = ("std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
                   "float64[] effort\n" + rule + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n"
                   "string frame_id\n" + rule + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")

    def cols(prefix: str) -> list[int]:
        return [k for k, h in enumerate(header) if h.startswith(prefix)]

    q, qd, ref = cols("q_"), cols("qd_"), cols("tau_ext_")
    tau = [k for k in cols("tau_") if k not in ref]
    names = [header[k][2:].split(" ")[0] for k in q]
    t0 = 1_767_225_600 * 10**9
    kwargs: dict[str, Any] = ({"compression": CompressionType.NONE, "enable_crcs": False, "chunk_size": 8192}
                              if raw else {})
    with open(path, "wb") as fh:
        writer = Writer(fh, **kwargs)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", joint_state)
        if description is not None:
            st = writer.register_msgdef("std_msgs/msg/String", "string data\n")
            writer.write_message("/robot_description", st, {"data": description}, log_time=t0, publish_time=t0)
        for r in rows:
            ns = t0 + round(r[0] * 1e9)
            stamp = {"sec": ns // 10**9, "nanosec": ns % 10**9}
            msg = {"header": {"stamp": stamp, "frame_id": ""}, "name": names, "position": [r[k] for k in q],
                   "velocity": [r[k] for k in qd], "effort": [r[k] for k in tau]}
            writer.write_message("/joint_states", js, msg, log_time=ns, publish_time=ns)
            if ref:
                truth = {"header": {"stamp": stamp, "frame_id": ""}, "name": names, "position": [],
                         "velocity": [], "effort": [r[k] for k in ref]}
                writer.write_message("/ground_truth/tau_ext", js, truth, log_time=ns, publish_time=ns)
        writer.finish()
    return path


# ------------------------------------------------------------------ mutations

_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
#: Replacements for a number in a text log: overflows, huge exponents, long digit runs, odd floats.
_ODD_NUMBERS = (b"1e400", b"-1e400", b"1e245", b"9" * 25, b"18446744073709551616", b"nan", b"inf", b"-0",
                b"1e-320", b"0x7fffffff", b"9223372036854775808", b"1" * 400, b"")


def mutate(data: bytes, rng: random.Random, text: bool) -> tuple[bytes, str]:
    """One to three mutations of ``data``: bit flips, truncation, insertion of random or copied bytes,
    a duplicated or deleted record (a line of a text log, a span of a binary one), and for text logs a
    number replaced by an odd one. Returns the mutant and what was done."""
    out = bytearray(data)
    done: list[str] = []
    for _ in range(rng.randint(1, 3)):
        ops = ["flip", "truncate", "insert", "duplicate", "delete"] + (["number"] * 3 + ["stamps"] if text else [])
        op = rng.choice(ops)
        n = len(out)
        if n == 0:
            break
        if op == "flip":
            for _ in range(rng.randint(1, 8)):
                i = rng.randrange(n)
                out[i] ^= 1 << rng.randrange(8)
        elif op == "truncate":
            del out[rng.randrange(n):]
        elif op == "insert":
            i = rng.randrange(n + 1)
            if rng.random() < 0.5:
                blob = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
            else:
                j = rng.randrange(n)
                blob = bytes(out[j: j + rng.randint(1, 256)])
            out[i:i] = blob
        elif op in ("duplicate", "delete"):
            i, j = _record(out, rng, text)
            if op == "duplicate":
                out[j:j] = out[i:j]
            else:
                del out[i:j]
        elif op == "stamps":  # the first number of a run of lines (a whole CAN cycle's time stamps)
            odd = rng.choice(_ODD_NUMBERS)
            pos = out.rfind(b"\n", 0, rng.randrange(n)) + 1
            for _ in range(rng.randint(1, 12)):
                m = _NUMBER.search(bytes(out), pos)
                if m is None:
                    break
                out[m.start():m.end()] = odd
                nxt = out.find(b"\n", m.start())
                if nxt < 0:
                    break
                pos = nxt + 1
        else:
            spans = [m.span() for m in _NUMBER.finditer(bytes(out), rng.randrange(n))][:50]
            if spans:
                i, j = rng.choice(spans)
                out[i:j] = rng.choice(_ODD_NUMBERS)
        done.append(op)
    return bytes(out), "+".join(done)


def _record(data: bytearray, rng: random.Random, text: bool) -> tuple[int, int]:
    n = len(data)
    if text:
        start = data.rfind(b"\n", 0, rng.randrange(n)) + 1
        end = data.find(b"\n", start)
        return start, (n if end < 0 else end + 1)
    i = rng.randrange(n)
    return i, min(n, i + rng.randint(4, 512))


# ------------------------------------------------------------------ reading in workers

def read_one(path: str, analyse: bool = True) -> dict[str, Any]:
    """Read one log as ``analyze`` does (in a worker) — and, when it gives samples and ``analyse``, run the
    FTO over them; then describe it as ``info`` does: the outcome, any warning and what fd 2 received.

    ``info`` reads the joint states with the same call (``check_record(open_log(path))``, no options), so
    its description of them is made from this one read (:func:`~fto_fmi.cli.info.joint_states_info`, before
    the FTO runs) instead of reading the file a third time; the rest of ``info`` (the format's describer)
    reads the file itself."""
    import numpy as np

    from fto_fmi.analysis import AnalyzeOptions, run_analysis
    from fto_fmi.capture import captured_stderr
    from fto_fmi.cli.info import describe_log, joint_states_info
    from fto_fmi.errors import FtoError
    from fto_fmi.logs import open_log
    from fto_fmi.logs.guard import HARD_LIMITS
    from fto_fmi.plausibility import check_record

    result: dict[str, Any]
    joint_states: dict[str, Any] | None = None
    stage = "read"
    with captured_stderr() as err, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            s = check_record(open_log(path))
            arrays = {"time": s.t, "position": s.q, "velocity": s.qd, "effort": s.tau}
            bad = [k for k, a in arrays.items() if not (np.isfinite(a).all()
                                                        and (np.abs(a) <= HARD_LIMITS[k][0]).all())]
            result = {"outcome": "samples", "samples": len(s), "unbounded": bad}
            stage = "info"
            joint_states = joint_states_info(s)
            if analyse and not bad:
                stage = "analyse"
                try:
                    run_analysis(s, AnalyzeOptions(observers=("FTO",), plots=False, overlay=False))
                except FtoError as exc:
                    result["analysis_error"] = str(exc)
        except FtoError as exc:
            if stage == "read":
                result = {"outcome": "error", "type": type(exc).__name__, "message": str(exc)}
                joint_states = {"error": str(exc)}
            else:  # info's summary of read samples, or the FTO outside its own try: not expected to raise
                result = {"outcome": "crash", "type": f"{type(exc).__name__} ({stage})",
                          "message": "".join(traceback.format_exception(exc))[-3000:]}
        except BaseException as exc:  # noqa: BLE001 - exactly what the fuzzer looks for
            result = {"outcome": "crash", "type": f"{type(exc).__name__} ({stage})",
                      "message": "".join(traceback.format_exception(exc))[-3000:]}
        if result["outcome"] != "crash":
            try:
                describe_log(path, joint_states=joint_states)
            except FtoError as exc:
                result["info_error"] = str(exc)
            except BaseException as exc:  # noqa: BLE001
                result = {"outcome": "crash", "type": f"{type(exc).__name__} (info)",
                          "message": "".join(traceback.format_exception(exc))[-3000:]}
    result["warnings"] = [f"{w.category.__name__}: {w.message}" for w in caught]
    result["stderr"] = err.text[:2000]
    return result


def verdict(result: dict[str, Any]) -> str | None:
    """Why a worker's result is a finding (None: it passes)."""
    if result["outcome"] == "crash":
        return f"{result['type']} escaped: {result['message']}"
    if result["outcome"] == "error" and ("\n" in result["message"] or not result["message"].strip()):
        return f"{result['type']} message is not one line: {result['message']!r}"
    for key in ("analysis_error", "info_error"):
        if key in result and ("\n" in result[key] or not result[key].strip()):
            return f"{key} is not one line: {result[key]!r}"
    if result["outcome"] == "samples" and result["unbounded"]:
        return f"samples with non-finite or unbounded {result['unbounded']}"
    if [w for w in result["warnings"] if not w.startswith("ResourceWarning")]:  # hidden by Python by default
        return f"warnings reached the user: {result['warnings'][:3]}"
    if result["stderr"].strip():
        return f"printed on stderr: {result['stderr'][:300]!r}"
    return None


def _worker(conn: Any) -> None:
    import fto_fmi.analysis  # noqa: F401 - the imports first: a read's time limit covers the read only
    import fto_fmi.cli.info  # noqa: F401
    import fto_fmi.logs  # noqa: F401

    conn.send("ready")
    while True:
        try:
            path = conn.recv()
        except EOFError:
            return
        if path is None:
            return
        conn.send(read_one(path))


@dataclass
class Finding:
    """One mutant that did not pass."""

    path: Path
    seed: str
    ops: str
    reason: str


#: What the workers' forkserver imports once (the readers, the FTO, ``info``), so that a worker — a fork of
#: that clean process, not of pytest — starts in milliseconds instead of importing them again (~2 s of CPU).
PRELOAD = ("fto_fmi.analysis", "fto_fmi.cli.info", "fto_fmi.logs", "fto_fmi.capture", "fto_fmi.plausibility",
           "log_fuzz_support")


class Pool:
    """Worker processes (forks of a forkserver, so each starts clean, with the readers imported) reading one
    file at a time with a time limit; a worker that hangs is killed and replaced."""

    def __init__(self, size: int) -> None:
        self.ctx = mp.get_context("forkserver")
        self.ctx.set_forkserver_preload(list(PRELOAD))  # no effect if this process's forkserver already runs
        self.workers: list[tuple[Any, Any]] = [self._start() for _ in range(size)]

    def _start(self) -> tuple[Any, Any]:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker, args=(child,), daemon=True)
        proc.start()
        child.close()
        if not parent.poll(STARTUP) or parent.recv() != "ready":
            proc.kill()
            raise RuntimeError(f"a fuzz worker did not start within {STARTUP:g} s")
        return proc, parent

    def map(self, paths: list[str], timeout: float = TIMEOUT) -> list[dict[str, Any]]:
        """Results in order; a read still running after ``timeout`` s is ``{"outcome": "hang"}``."""
        import time

        results: list[dict[str, Any] | None] = [None] * len(paths)
        queue = list(enumerate(paths))
        busy: dict[int, tuple[int, float]] = {}  # worker slot -> (path index, start time)
        while queue or busy:
            for slot in range(len(self.workers)):
                if slot not in busy and queue:
                    k, p = queue.pop(0)
                    self.workers[slot][1].send(p)
                    busy[slot] = (k, time.monotonic())
            for slot, (k, started) in list(busy.items()):
                proc, conn = self.workers[slot]
                if conn.poll(0.01):
                    try:
                        results[k] = conn.recv()
                    except (EOFError, OSError):  # the worker died (a segfault in a C reader)
                        results[k] = {"outcome": "crash", "type": "worker died",
                                      "message": f"exit code {proc.exitcode}", "warnings": [], "stderr": ""}
                        self._replace(slot)
                    del busy[slot]
                elif not proc.is_alive():
                    results[k] = {"outcome": "crash", "type": "worker died",
                                  "message": f"exit code {proc.exitcode}", "warnings": [], "stderr": ""}
                    self._replace(slot)
                    del busy[slot]
                elif time.monotonic() - started > timeout:
                    results[k] = {"outcome": "hang", "warnings": [], "stderr": ""}
                    self._replace(slot)
                    del busy[slot]
        return [r if r is not None else {"outcome": "hang"} for r in results]

    def _replace(self, slot: int) -> None:
        proc, conn = self.workers[slot]
        proc.kill()
        proc.join(5)
        conn.close()
        self.workers[slot] = self._start()

    def close(self) -> None:
        """Stop every worker."""
        for proc, conn in self.workers:
            try:
                conn.send(None)
            except OSError:
                pass
            proc.join(5)
            if proc.is_alive():
                proc.kill()
                proc.join(5)
            conn.close()


def hang_verdict(result: dict[str, Any]) -> str | None:
    """:func:`verdict`, plus a hang."""
    if result["outcome"] == "hang":
        return f"no result within {TIMEOUT:g} s (a hang)"
    return verdict(result)


def fresh_dir(prefix: str) -> Path:
    """A new temporary folder (kept: findings are copied out of it by hand into tests/data/regress/)."""
    return Path(tempfile.mkdtemp(prefix=prefix))


def env_int(name: str, default: int) -> int:
    """An integer setting from the environment (for longer local campaigns)."""
    value = os.environ.get(name, "").strip()
    return int(value) if value else default
