"""The shared tail of every reader: decoded arrays → checked, de-duplicated :class:`JointSamples`.

Rules (the same for MCAP, CAN logs and tables; documented in ``logs/README.md``):

- **Non-finite values** (NaN/Inf) in time, position, velocity, torque or reference → :class:`SampleError`
  naming the file and the index of the first bad record (as the file counts them: message, row, cycle).
- **Decreasing time** → :class:`LogError` naming the index and both times: reordering would hide a clock
  fault, so the reader refuses; crop or fix the log.
- **Duplicate time** (equal to the previous record's) → the later record is dropped and counted
  (``duplicate_timestamps``), as republished or double-logged samples are common and harmless.
- **Missing velocity** → derived from position (:mod:`fto_fmi.logs.velocity`) and counted.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import LogError, SampleError
from ..samples import JointSamples
from .guard import HARD_LIMITS, check_magnitude
from .report import ReadReport
from .velocity import derive_velocity

T0_KEY = "t0_ns"  #: meta key: absolute time (ns, the file's clock) of the first sample, t = 0 s


def relative_seconds(t_ns: np.ndarray) -> tuple[np.ndarray, int]:
    """Integer ns times → (seconds since the first, float64; the first time in ns)."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    if t_ns.size == 0:
        return np.zeros(0), 0
    t0 = int(t_ns[0])
    t = (t_ns - t0).astype(np.float64)
    t /= 1e9
    return t, t0


def _first_nonfinite(arrays: Sequence[tuple[str, np.ndarray | None]]) -> tuple[int, str] | None:
    best: tuple[int, str] | None = None
    for name, arr in arrays:
        if arr is None:
            continue
        bad = ~np.isfinite(arr)
        if bad.ndim > 1:
            bad = bad.any(axis=tuple(range(1, bad.ndim)))
        if bad.any():
            idx = int(np.argmax(bad))
            if best is None or idx < best[0]:
                best = (idx, name)
    return best


def _within(arr: np.ndarray | None, limit: float) -> bool:
    """True if every value of ``arr`` is finite with |value| <= ``limit`` (None: nothing to check): two
    passes, min and max, no temporary array (NaN makes both comparisons false)."""
    if arr is None or arr.size == 0:
        return True
    return bool(-limit <= np.min(arr) and np.max(arr) <= limit)


def finish_samples(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None, tau: np.ndarray,
                   names: Sequence[str], *, source: str, report: ReadReport,
                   ref: np.ndarray | None = None, meta: dict[str, object] | None = None,
                   record: str = "sample", cutoff_hz: float | None = None) -> JointSamples:
    """Apply the rules above to t [N] (s), q/qd/tau/ref [N, n] and build the samples.

    ``record`` names what an index counts in messages ("message 12 of /joint_states", "row", "cycle").
    The report is attached as ``meta["read_report"]``.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        raise LogError(f"{source}: no joint samples found; check the topic / joint map / columns")
    checked = (("time", t), ("position", q), ("velocity", qd), ("effort", tau), ("reference torque", ref))
    if not all(_within(arr, HARD_LIMITS[quantity][0]) for quantity, arr in checked):
        # something is wrong: the checks one by one, in their order, name the first problem
        bad = _first_nonfinite([("t", t), ("position", q), ("velocity", qd), ("effort", tau),
                                ("reference torque", ref)])
        if bad is not None:
            raise SampleError(f"{source}: non-finite {bad[1]} (NaN or Inf) at {record} {bad[0]}; "
                              "clean or crop the record")
        for quantity, arr in checked:
            check_magnitude(quantity, arr, source=source, record=record)
    dt = np.diff(t)
    increasing = dt.size == 0 or bool(dt.min() > 0)  # (t is finite here) then no decrease, no duplicate
    if not increasing and (dt < 0).any():
        k = int(np.argmax(dt < 0)) + 1
        raise LogError(f"{source}: time goes backwards at {record} {k} (t={t[k]:.9f} s after "
                       f"{t[k - 1]:.9f} s); fix the clock or crop the log")
    dup = np.zeros(0, dtype=np.int64) if increasing else np.flatnonzero(dt == 0) + 1
    if dup.size:
        report.count("duplicate_timestamps", int(dup.size),
                     f"{dup.size} {record}(s) repeat the previous timestamp (first at {record} {dup[0]}, "
                     f"t={t[dup[0]]:.9f} s); kept the first of each")
        keep = np.ones(t.size, dtype=bool)
        keep[dup] = False
        t, q, tau = t[keep], q[keep], tau[keep]
        qd = None if qd is None else qd[keep]
        ref = None if ref is None else ref[keep]
    if qd is None:
        qd = derive_velocity(t, q, report, cutoff_hz=cutoff_hz, where=source)
    full_meta: dict[str, object] = dict(meta or {})
    full_meta["read_report"] = report
    return JointSamples(t, q, qd, tau, tuple(names), ref, source=source, meta=full_meta)


def apply_joint_map(samples: JointSamples, joint_map: object) -> JointSamples:
    """Convert a JointState/table record with a joint map (matched by joint name; the map's message and
    signal names are CAN-only and ignored here): ``SI = gain · value + offset`` for position, velocity
    and effort, where effort as motor current uses ``gain = sign · scale · torque_constant · gear_ratio``.
    The result has the map's joints, in the map's order; a joint the log lacks is a :class:`LogError`."""
    from dataclasses import replace

    from .joint_map import JointMap

    assert isinstance(joint_map, JointMap)
    missing = [nm for nm in joint_map.joint_names if nm not in samples.joint_names]
    if missing:
        raise LogError(f"{samples.source}: joint map {joint_map.source} names joints {missing} that the log "
                       f"lacks; log has {list(samples.joint_names)}, map has {list(joint_map.joint_names)}")
    s = samples.reorder(joint_map.joint_names)
    report = s.meta.get("read_report")
    derived = isinstance(report, ReadReport) and report["velocity_derived"] > 0
    q, qd, tau = s.q.copy(), s.qd.copy(), s.tau.copy()
    for j, joint in enumerate(joint_map.joints):
        q[:, j] = joint.position.gain * q[:, j] + joint.position.offset
        tau[:, j] = joint.effort.gain * tau[:, j] + joint.effort.offset
        if derived:  # the velocity filter is linear: the derivative of gain·q + offset is gain·q̇
            qd[:, j] = joint.position.gain * qd[:, j]
        elif joint.velocity is not None:
            qd[:, j] = joint.velocity.gain * qd[:, j] + joint.velocity.offset
    return replace(s, q=q, qd=qd, tau=tau, meta=dict(s.meta) | {"joint_map": joint_map.source})
