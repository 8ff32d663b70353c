"""CAN logs → joint samples: guarded python-can readers (:mod:`fto_fmi.can.logfile`) → the shared sample
former (:class:`~fto_fmi.can.assembler.CycleAssembler`) → samples.

Formats by suffix: candump ``.log``, Vector ``.asc``, ``.blf``, ``.trc``, python-can ``.csv`` (header
``timestamp,arbitration_id,...``), each optionally ``.gz``; every one read with absolute timestamps.
Frames are decoded with the DBC (cantools) through a joint map (:class:`~fto_fmi.can.joint_map.JointMap`);
the sample former's rules apply and every count lands in the :class:`ReadReport`. Sample time is the
earliest frame of the tick (1 µs resolution); samples are in seconds since the first one, its absolute time
in ns is ``meta["t0_ns"]``. :func:`write_can_log` writes frames in any of these formats, atomically.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..can.assembler import Cycle, CycleAssembler
from ..can.dbc import load_dbc
from ..can.joint_map import JointMap
from ..can.logfile import SUFFIXES, CanLogFile, base_suffix, is_can_csv
from ..errors import LogError
from ..samples import RESETS_KEY, JointSamples
from .assemble import T0_KEY, finish_samples, relative_seconds
from .guard import time_to_int
from .report import ReadReport

__all__ = ["SUFFIXES", "TRUTH_GAP_LIMIT", "base_suffix", "is_can_csv", "read_can_log", "resolve_map",
           "write_can_log"]

#: Sample-former counter → warning text; counted only when non-zero.
_COUNTERS = {
    "unknown_ids": "frame(s) with IDs not in the DBC, ignored",
    "unused_frames": "frame(s) of DBC messages the joint map does not use, ignored",
    "bad_dlc": "frame(s) whose length differs from the DBC, ignored",
    "decode_errors": "frame(s) the DBC cannot decode, ignored",
    "error_frames": "CAN error frame(s), ignored",
    "remote_frames": "remote frame(s), ignored",
    "dropped_cycles": "tick(s) missing a joint's frame, dropped (never completed from another tick)",
    "ambiguous_frames": "frame(s) that fit no single tick, dropped",
    "late_frames": "frame(s) of a tick already decided, dropped",
    "unassigned_frames": "frame(s) no tick claims (before the first trigger, or after a lost one), dropped",
    "superseded_frames": "frame(s) superseded before their trigger came (a trigger lost?), dropped",
    "held_values": "value(s) held from an earlier frame of a slower signal",
    "truth_missing": "tick(s) without the ground-truth frame",
    "gaps": "silence(s) longer than the assembler's gap",
    "time_jumps": "time jump(s) backwards",
    "restarts": "position jump(s) (arm restart?)",
    "irregular_intervals": "sample interval(s) more than half a period off the cycle (a bursty sender or the "
                           "interface's timestamps): the estimates around them are unreliable; for an arm on a "
                           "fixed cycle give --rate HZ",
}
#: Counters that are information, not damage (no warning text in the report).
_QUIET = {"unused_frames"}


def resolve_map(joint_map: JointMap | str | Path | None, dbc: Any) -> tuple[JointMap, Any]:
    """(joint map, cantools database): the map from a path or object (default: the simulated arm's), the DBC
    from ``dbc`` (path or database), else the map's ``dbc`` entry, else the packaged arm DBC."""
    if joint_map is None:
        jm = JointMap.default()
    elif isinstance(joint_map, JointMap):
        jm = joint_map
    else:
        jm = JointMap.load(joint_map)
    if dbc is None or isinstance(dbc, str | Path):
        db = load_dbc(dbc) if dbc is not None else jm.load_dbc()
    else:
        db = dbc
    jm.validate(db)
    return jm, db


def read_can_log(path: str | Path, *, joint_map: JointMap | str | Path | None = None, dbc: Any = None,
                 cutoff_hz: float | None = None, report: ReadReport | None = None,
                 assembler: Mapping[str, float] | None = None) -> JointSamples:
    """Joint samples from a CAN log (see the module docstring); ``assembler``: options ``gap`` (s),
    ``jump`` (rad), ``period`` (s, grid clock) of :class:`~fto_fmi.can.assembler.CycleAssembler`."""
    path = Path(path)
    report = report or ReadReport(str(path))
    jm, db = resolve_map(joint_map, dbc)
    options: dict[str, Any] = dict(assembler or {})
    asm = CycleAssembler(jm, db, **options)
    n = jm.n_joints
    t_us: list[int] = []
    rows: list[np.ndarray] = []   # per sample: q, qd, tau, ref stacked [4, n]
    resets: list[tuple[int, str]] = []

    def take(cycles: Iterable[Cycle]) -> None:
        for c in cycles:
            t_us.append(time_to_int(c.t, 1e6, f"{path}: cycle {len(rows)}"))
            row = np.full((4, n), np.nan)
            row[0], row[2] = c.q, c.tau
            if c.qd is not None:
                row[1] = c.qd
            if c.tau_ext_ref is not None:
                row[3] = c.tau_ext_ref
            rows.append(row)
            if c.reset and c.index > 0:
                resets.append((len(rows) - 1, str(c.reason)))

    log = CanLogFile(path)
    for msg in log.frames():
        take(asm.feed(msg))
    frames = log.frames_read
    report.count("unparsed_records", log.skipped,
                 f"{log.skipped} record(s) the {base_suffix(path)} reader could not parse and skipped "
                 f"(first: {log.first_skipped})")
    take(asm.flush())
    counters = asm.counters.as_dict()
    for key, text in _COUNTERS.items():
        value = int(counters.get(key, 0))  # type: ignore[call-overload]
        if key == "held_values" and value:
            text += f" (oldest {float(counters['held_max_age_s']) * 1e3:.3g} ms)"  # type: ignore[arg-type]
        report.count(key, value, f"{value} {text}" if value and key not in _QUIET else None)
    missing = {k: v for k, v in asm.counters.missing.items() if v}
    if missing:
        report.info["dropped_cycles_by_joint"] = missing
    report.info.update({"frames": frames, "cycles": len(rows), "sampling": jm.sampling.describe()})
    if not rows:
        raise LogError(f"{path}: no complete sample in {frames} frame(s) (counters: "
                       f"{ {k: v for k, v in counters.items() if v and k != 'missing'} }); check the joint map "
                       f"{jm.source} and the DBC")
    arr = np.stack(rows)
    t, t0 = relative_seconds(np.asarray(t_us, dtype=np.int64) * 1000)
    ref = None
    if jm.has_truth:
        ref = _reference(t, arr[:, 3], report)
    meta: dict[str, object] = {T0_KEY: t0, "format": "can", "joint_map": jm.source,
                               RESETS_KEY: [(float(t[i]), reason) for i, reason in resets]}
    return finish_samples(t, arr[:, 0], arr[:, 1] if jm.has_velocity else None, arr[:, 2], jm.joint_names,
                          source=str(path), report=report, ref=ref, meta=meta, record="cycle",
                          cutoff_hz=cutoff_hz)


#: Largest share of cycles without a truth frame that is bridged by interpolation (else: no reference).
TRUTH_GAP_LIMIT = 0.01


def _reference(t: np.ndarray, truth: np.ndarray, report: ReadReport) -> np.ndarray | None:
    """The truth of every cycle; cycles without it (up to :data:`TRUTH_GAP_LIMIT` of them) are
    interpolated linearly from their neighbours (held at the ends) and counted."""
    have = np.isfinite(truth).all(axis=1)
    lacking = int((~have).sum())
    if lacking == 0:
        return truth
    if not have.any() or lacking > TRUTH_GAP_LIMIT * have.size:
        report.count("reference_missing", 1, f"ground truth missing in {lacking} of {have.size} cycles; "
                     "no reference torque")
        return None
    report.count("reference_interpolated", lacking, f"ground truth missing in {lacking} of {have.size} "
                 "cycles; interpolated from the neighbouring cycles")
    out = truth.copy()
    for j in range(truth.shape[1]):
        out[~have, j] = np.interp(t[~have], t[have], truth[have, j])
    return out


def write_can_log(frames: Iterable[Any], path: str | Path, *, channel: str = "can0") -> int:
    """Write python-can messages to a log whose format the suffix picks (see :data:`SUFFIXES`),
    atomically. Returns the number of frames written."""
    import can

    path = Path(path)
    suffix = base_suffix(path)
    writers = {".log": can.CanutilsLogWriter, ".asc": can.ASCWriter, ".blf": can.BLFWriter,
               ".trc": can.TRCWriter, ".csv": can.CSVWriter}
    if suffix not in writers or path.suffix.lower() == ".gz":
        raise LogError(f"{path}: CAN log suffix must be one of {', '.join(SUFFIXES)}")
    count = 0
    with atomic_path(path) as tmp:
        kwargs: dict[str, Any] = {"channel": channel} if suffix == ".log" else {}
        writer = writers[suffix](tmp, **kwargs)
        try:
            for msg in frames:
                writer.on_message_received(msg)
                count += 1
        finally:
            writer.stop()
        if suffix == ".trc":  # the TRC header names the file it was written to: name the final one
            with open(tmp, encoding="utf-8", newline="") as fh:
                text = fh.read()
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text.replace(str(tmp.resolve()), str(path.resolve()), 1))
    return count
