"""A ROS 2 MCAP record's joint samples in chunks of a fixed number of samples, for an analysis whose memory
must not grow with the record (:mod:`fto_fmi.analysis.chunked`).

:func:`read_mcap` assembles the whole record before it applies the record-wide rules (the clock, duplicate
and decreasing times, gaps, plausibility: :mod:`fto_fmi.logs.joint_states`, :mod:`fto_fmi.logs.gaps`,
:mod:`fto_fmi.plausibility`). Here the file is read twice, one MCAP chunk in memory at a time, through the
same per-batch decoder (:class:`~fto_fmi.logs.joint_states.JointStateCollector`):

1. :func:`survey` — what the rules need from the whole record, in bounded memory: the joints, the columns
   NaN in every message, the clock's zero/reset stamps and backwards steps, per candidate clock (stamps,
   log times) the duplicate times, the exact median sample interval (value counts of the intervals) and the
   plausibility aggregates (first rows, frozen columns, position span and peak, travel by velocity);
2. :func:`plan_record` — the decisions and warnings :func:`read_mcap` and :func:`~fto_fmi.plausibility.check_record`
   would reach on the whole record (the same counters, the same one-line warnings);
3. :func:`sample_chunks` — the samples again, the decisions applied (clock, duplicates dropped, a reset
   after each gap, a frozen velocity replaced by the backward difference), as :class:`SampleChunk` s of
   ``rows`` samples; the gaps' counter and warning are final once the iterator is exhausted.

What needs the whole record in memory is refused with a one-line :class:`ChunkedUnsupported` (an
:class:`~fto_fmi.errors.LogError`) naming the way out (``--in-memory``): a record without velocity (the
derived velocity's filter), a reference on other stamps than the joint states (interpolated), joint sets that
grow mid-record, a record without ``/joint_states`` and no ``--topic``. Times in s (int64 ns at the file),
positions in rad, torques in N·m.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from mcap.records import Channel, Schema

from ..errors import LogError, SampleError
from ..plausibility import Finding, findings_from_aggregates
from .assemble import _first_nonfinite
from .clock import PREFIX_LIMIT, check_clock
from .gaps import GAP_PERIODS, NAMED, check_max_gap
from .guard import check_magnitude
from .joint_states import (
    GROUND_TRUTH_TOPIC,
    JOINT_STATES_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    JointStateCollector,
    _description,
    collector_kind,
    decompress_messages,
)
from .mcap_scan import READ_THREADS, McapScanner, MessageBatch
from .read_threads import read_threads
from .report import ReadReport

#: Distinct sample intervals the exact median keeps (16 B each); beyond, the record is refused.
MAX_DISTINCT = 1 << 22
#: Zero stamps and backwards steps remembered for the clock rules (beyond, the record is refused).
MAX_MARKS = 1 << 20


class ChunkedUnsupported(LogError):
    """A record the chunked reader cannot analyse exactly (the whole-record path can)."""


def _refuse(where: object, why: str) -> ChunkedUnsupported:
    return ChunkedUnsupported(f"{where}: {why}; the chunked analysis cannot treat it exactly: analyse it in "
                              "memory (--in-memory)")


class ExactMedian:
    """The median of a stream of values, exactly as ``np.median`` of them all (value counts kept)."""

    def __init__(self, where: object) -> None:
        self.where = where
        self._vals: list[np.ndarray] = []
        self._cnts: list[np.ndarray] = []
        self._pending = 0

    def add(self, values: np.ndarray) -> None:
        """Count ``values`` (1-D)."""
        if values.size == 0:
            return
        u, c = np.unique(values, return_counts=True)
        self._vals.append(u)
        self._cnts.append(c)
        self._pending += u.size
        if self._pending > 1 << 18:
            self._compact()

    def _compact(self) -> None:
        if len(self._vals) > 1:
            u, inv = np.unique(np.concatenate(self._vals), return_inverse=True)
            c = np.bincount(inv, weights=np.concatenate(self._cnts)).astype(np.int64)
            self._vals, self._cnts = [u], [c]
            if u.size > MAX_DISTINCT:
                raise _refuse(self.where, f"more than {MAX_DISTINCT} distinct sample intervals")
        self._pending = 0

    def value(self) -> float | None:
        """The median (None with no values)."""
        self._compact()
        if not self._vals:
            return None
        u, c = self._vals[0], np.cumsum(self._cnts[0])
        n = int(c[-1])
        lo = u[int(np.searchsorted(c, (n - 1) // 2 + 1))]
        hi = u[int(np.searchsorted(c, n // 2 + 1))]
        return float(np.median(np.array([lo, hi])))


@dataclass
class _Clock:
    """Per candidate clock (stamps or log times): what the record-wide rules read from its times."""

    t0_ns: int | None = None
    last_ns: int | None = None
    last_t: float | None = None
    n: int = 0
    dups: int = 0
    first_dup: tuple[int, float] | None = None
    backwards: tuple[int, float, float] | None = None
    travel: np.ndarray | None = None
    median: ExactMedian | None = None

    def add(self, ns: np.ndarray, qd: np.ndarray, offset: int) -> None:
        if self.t0_ns is None:
            self.t0_ns = int(ns[0])
        t = (ns - self.t0_ns).astype(np.float64) / 1e9
        prev = np.concatenate([[t[0] if self.last_t is None else self.last_t], t])
        dt = np.diff(prev)
        if self.last_t is None:
            dt = dt[1:]
            rows = qd[1:]
            k0 = offset + 1
        else:
            rows = qd
            k0 = offset
        if self.backwards is None and (dt < 0).any():
            k = int(np.argmax(dt < 0))
            self.backwards = (k0 + k, float(t[k + (k0 - offset)]), float(prev[k + (k0 - offset)]))
        dup = np.flatnonzero(dt == 0)
        if dup.size:
            if self.first_dup is None:
                self.first_dup = (k0 + int(dup[0]), float(t[int(dup[0]) + (k0 - offset)]))
            self.dups += int(dup.size)
        assert self.median is not None
        self.median.add(dt[dt > 0])
        with np.errstate(over="ignore", invalid="ignore"):
            step = np.sum(np.abs(rows) * dt[:, None], axis=0)
        self.travel = step if self.travel is None else self.travel + step
        self.last_t = float(t[-1])
        self.last_ns = int(ns[-1])
        self.n += int(ns.size)


def _batches(path: Path, topic: str, truth_topic: str, report: ReadReport, allow_truncated: bool
             ) -> Iterator[tuple[str, object]]:
    """("main" | "truth", collector of one batch) and ("description", text) in file order; ("end", scanner)."""
    scanner = McapScanner(path, report, allow_truncated=allow_truncated, threads=read_threads(READ_THREADS))
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str, Schema | None]] = {}
    strings: dict[int, str] = {}
    for item in scanner:
        if isinstance(item, Schema):
            schemas[item.id] = item
        elif isinstance(item, Channel):
            schema = schemas.get(item.schema_id)
            if item.topic == ROBOT_DESCRIPTION_TOPIC and item.topic != topic:
                strings[item.id] = item.message_encoding
            elif item.topic in (topic, truth_topic):
                kind = collector_kind(item, schema)
                if kind is None:
                    if item.topic == topic:
                        raise LogError(f"{path}: topic {item.topic} does not read as sensor_msgs/msg/JointState"
                                       " (CDR or JSON with header, name, position, effort); choose the "
                                       "joint-state topic")
                    continue
                channels[item.id] = ("main" if item.topic == topic else "truth", kind, schema)
        elif isinstance(item, MessageBatch):
            for cid in np.unique(item.channel_ids).tolist():
                if cid in channels:
                    role, kind, schema = channels[cid]
                    coll = JointStateCollector(str(path), topic if role == "main" else truth_topic, kind, schema,
                                               truth=role == "truth")
                    coll.add(item.select(cid), report)
                    if coll.groups:
                        yield role, coll
                elif cid in strings:
                    sub = decompress_messages(item.select(cid), str(path), report)
                    yield "description", _description(sub.payload(len(sub) - 1), strings[cid],
                                                      f"{path}: topic {ROBOT_DESCRIPTION_TOPIC}")
    yield "end", scanner


#: Joint-state samples waiting for their ground truth (a file that writes them far apart is refused).
MAX_PENDING = 1 << 20


class _Aligner:
    """Pairs joint-state rows with ground-truth rows on identical (stamp, log time), in file order."""

    def __init__(self, where: object, truth: bool) -> None:
        self.where = where
        self.truth = truth
        self._main: list[tuple[np.ndarray, ...]] = []
        self._ref: list[tuple[np.ndarray, ...]] = []

    def push(self, role: str, rows: tuple[np.ndarray, ...]) -> list[tuple[np.ndarray, ...]]:
        """Add rows (stamps, log times, arrays...); return the joint-state rows now complete, with the
        reference effort appended when there is ground truth."""
        (self._main if role == "main" else self._ref).append(rows)
        if not self.truth:
            out, self._main = self._main, []
            return out
        n_main = sum(r[0].size for r in self._main)
        n_ref = sum(r[0].size for r in self._ref)
        if n_main - n_ref > MAX_PENDING or n_ref - n_main > MAX_PENDING:
            raise _refuse(self.where, f"the ground truth {GROUND_TRUTH_TOPIC} is stored far from the joint states "
                          f"(more than {MAX_PENDING} samples apart)")
        k = min(n_main, n_ref)
        if k == 0:
            return []
        m = _cat(self._main)
        r = _cat(self._ref)
        if not (np.array_equal(m[0][:k], r[0][:k]) and np.array_equal(m[1][:k], r[1][:k])):
            raise _refuse(self.where, f"the ground truth {GROUND_TRUTH_TOPIC} is not on the joint states' stamps "
                          "(it would be interpolated)")
        self._main = [tuple(a[k:] for a in m)] if n_main > k else []
        self._ref = [tuple(a[k:] for a in r)] if n_ref > k else []
        return [(*(a[:k] for a in m), r[-1][:k])]

    def finish(self) -> None:
        """Every joint state has its ground truth (else the record is refused)."""
        if self.truth and (self._main or self._ref):
            raise _refuse(self.where, f"the ground truth {GROUND_TRUTH_TOPIC} has not one message per joint state")


def _cat(parts: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0])))


@dataclass
class _Rows:
    """The topic's selected messages batch by batch: ``names`` fixed by the first batch (or ``joints``)."""

    path: Path
    topic: str
    joints: tuple[str, ...] | None
    allow_truncated: bool
    report: ReadReport
    names: tuple[str, ...] | None = None
    kind: str = ""
    messages: int = 0
    skipped: int = 0
    first_skipped: int | None = None
    truth_names: set[str] = field(default_factory=set)
    truth_seen: bool = False
    description: str | None = None
    complete: bool = True

    def __iter__(self) -> Iterator[tuple[str, tuple[np.ndarray, ...]]]:
        """("main", (stamps, log ns, q, qd, tau)) and ("truth", (stamps, log ns, effort)) per batch."""
        self.names = self.joints
        early: list[JointStateCollector] = []
        for role, item in _batches(self.path, self.topic, GROUND_TRUTH_TOPIC, self.report, self.allow_truncated):
            if role == "description":
                self.description = str(item)
            elif role == "end":
                self.complete = bool(getattr(item, "complete", True))
            elif role == "truth":
                assert isinstance(item, JointStateCollector)
                self.truth_seen = True
                self.truth_names |= {nm for g in item.groups.values() for nm in g.names}
                if self.names is None:
                    early.append(item)
                else:
                    yield from self._truth(item)
            else:
                assert isinstance(item, JointStateCollector)
                if self.names is None:
                    self.names = item.names
                elif self.joints is None and item.names is not None and len(item.names) > len(self.names):
                    raise _refuse(self.path, f"topic {self.topic}: the joint set grows mid-record ({list(self.names)}"
                                  f" -> {list(item.names)}); give --joints")
                self.kind = item.kind
                yield "main", self._main(item)
                for coll in early:
                    yield from self._truth(coll)
                early = []

    def _main(self, coll: JointStateCollector) -> tuple[np.ndarray, ...]:
        assert self.names is not None
        scratch = ReadReport()
        _n, st, lt, q, qd, tau = coll.select(self.names, scratch, drop_nonfinite=False)
        if scratch["messages_without_joints"]:
            none = [g.first for g in coll.groups.values() if not any(nm in g.names for nm in self.names)]
            if self.first_skipped is None:
                self.first_skipped = self.messages + min(none)
            self.skipped += scratch["messages_without_joints"]
        self.messages += coll.seen
        if qd is None:
            raise _refuse(self.path, f"topic {self.topic} has no joint velocity (it would be derived from position)")
        return st.astype(np.int64), lt.astype(np.int64), q, qd, tau

    def _truth(self, coll: JointStateCollector) -> Iterator[tuple[str, tuple[np.ndarray, ...]]]:
        assert self.names is not None
        if all(nm in {n for g in coll.groups.values() for n in g.names} for nm in self.names):
            _n, st, lt, _q, _qd, eff = coll.select(self.names, ReadReport(), drop_nonfinite=False)
            yield "truth", (st.astype(np.int64), lt.astype(np.int64), eff)


@dataclass
class _Marks:
    """Zero stamps (with the step to the next stamp) and backwards steps of a stream of int64 ns times."""

    where: object
    last: int | None = None
    n: int = 0
    any_nonzero: bool = False
    #: [index (int), step to the next stamp (int; None: not yet known)] per zero step
    zeros: list[list[Any]] = field(default_factory=list)
    back: list[int] = field(default_factory=list)
    positive: ExactMedian | None = None

    def add(self, ns: np.ndarray) -> None:
        base = self.n if self.last is not None else self.n + 1
        steps = np.diff(ns) if self.last is None else np.diff(np.concatenate([[self.last], ns]))
        if self.zeros and self.zeros[-1][1] is None and self.zeros[-1][0] == self.n - 1:
            self.zeros[-1][1] = int(steps[0])
        for k in np.flatnonzero(ns <= 0).tolist():
            self.zeros.append([self.n + k, int(ns[k + 1] - ns[k]) if k + 1 < ns.size else None])
        self.back += (np.flatnonzero(steps < 0) + base).tolist()
        if self.positive is not None:
            self.positive.add(steps[steps > 0])
        self.any_nonzero |= bool(ns.any())
        if len(self.zeros) > MAX_MARKS or len(self.back) > MAX_MARKS:
            raise _refuse(self.where, f"more than {MAX_MARKS} zero stamps or backwards steps")
        self.last = int(ns[-1])
        self.n += int(ns.size)

    def bad_prefix(self) -> int:
        """:func:`fto_fmi.logs.clock._bad_prefix` of the whole stream."""
        n = self.n
        limit = max(int(PREFIX_LIMIT * n), 1)
        cut = 0
        zero = [z for z in self.zeros if z[0] <= limit]
        if zero:
            k = zero[-1][0] + 1
            typical = self.positive.value() if self.positive is not None else None
            step = self.zeros[self.zeros.index(zero[-1])][1]
            if k > 1 or (k < n and typical is not None and typical > 0 and step is not None
                         and step > 10 * typical):
                cut = k
        back = [k for k in self.back if k <= limit]
        if back:
            cut = max(cut, back[-1])
        return cut if cut <= limit else 0


@dataclass
class Survey:
    """What one pass over the record found (see the module docstring); ``skip`` messages left out."""

    rows: _Rows
    skip: int
    stamps: _Marks
    logs: _Marks
    clocks: dict[str, _Clock]
    n: int = 0
    truth: bool = False
    first: tuple[np.ndarray, ...] | None = None
    frozen: list[np.ndarray] = field(default_factory=list)
    alive: list[np.ndarray] = field(default_factory=list)
    q_min: np.ndarray | None = None
    q_max: np.ndarray | None = None
    q_peak: np.ndarray | None = None


def survey(path: str | Path, *, topic: str | None = None, joints: Sequence[str] | None = None,
           allow_truncated: bool = False, skip: int = 0, report: ReadReport | None = None) -> Survey:
    """One pass over the file: what the record-wide rules need (module docstring); ``skip``: messages of
    the topic (after the joint selection) left out at the start (a bad-stamp prefix)."""
    path = Path(path)
    rows = _Rows(path, topic or JOINT_STATES_TOPIC, None if joints is None else tuple(joints), allow_truncated,
                 report if report is not None else ReadReport(str(path)))
    sv = Survey(rows, skip, _Marks(path, positive=ExactMedian(path)), _Marks(path),
                {"stamp": _Clock(median=ExactMedian(path)), "log": _Clock(median=ExactMedian(path))})
    aligner = _Aligner(path, truth=True)
    far = False  # joint states dropped from the aligner before any ground truth came
    selected = 0
    for role, arrays in rows:
        if role == "truth":
            if far:
                raise _refuse(path, f"the ground truth {GROUND_TRUTH_TOPIC} is stored far from the joint states "
                              f"(more than {MAX_PENDING} samples apart)")
            sv.truth = True
            aligner.push("truth", arrays)
            continue
        if not sv.truth and sum(m[0].size for m in aligner._main) > MAX_PENDING:
            aligner._main, far = [], True
        aligner.push("main", arrays[:2])
        st, lt, q, qd, tau = arrays
        if selected + st.size <= skip:
            selected += st.size
            continue
        if selected < skip:
            cut = skip - selected
            st, lt, q, qd, tau = st[cut:], lt[cut:], q[cut:], qd[cut:], tau[cut:]
            selected = skip
        g0 = selected - skip
        selected += st.size
        sv.stamps.add(st)
        sv.logs.add(lt)
        sv.clocks["stamp"].add(st, qd, g0)
        sv.clocks["log"].add(lt, qd, g0)
        if sv.first is None:
            sv.first = (q[0].copy(), qd[0].copy(), tau[0].copy())
            sv.frozen = [np.ones(q.shape[1], dtype=bool) for _ in range(3)]
            sv.alive = [np.zeros(q.shape[1], dtype=bool) for _ in range(3)]
            sv.q_min, sv.q_max, sv.q_peak = q.min(axis=0), q.max(axis=0), np.abs(q).max(axis=0)
        for i, arr in enumerate((q, qd, tau)):
            sv.frozen[i] &= np.all(arr == sv.first[i], axis=0)
            sv.alive[i] |= np.isfinite(arr).any(axis=0)
        assert sv.q_min is not None and sv.q_max is not None and sv.q_peak is not None  # set with sv.first
        sv.q_min = np.fmin(sv.q_min, q.min(axis=0))
        sv.q_max = np.fmax(sv.q_max, q.max(axis=0))
        sv.q_peak = np.fmax(sv.q_peak, np.abs(q).max(axis=0))
    if rows.names is None or sv.first is None:
        raise LogError(f"{path}: no topic {rows.topic} with messages; choose the joint-state topic with --topic")
    sv.n = selected - skip
    if sv.truth and all(nm in rows.truth_names for nm in rows.names):
        aligner.finish()
    return sv


@dataclass
class Plan:
    """The decisions the whole-record reader would make, from a :class:`Survey`; ``report`` holds the
    reader's counters and warnings up to (not including) the gaps, which :func:`sample_chunks` adds."""

    path: Path
    topic: str
    names: tuple[str, ...]
    keep: np.ndarray            #: column indices of the joints kept (NaN-in-every-message ones left out)
    clock: str                  #: "stamp" or "log"
    cut: int                    #: messages dropped at the start (bad stamps)
    t0_ns: int
    n: int                      #: samples after duplicates are dropped
    median_dt: float | None     #: s
    gap: float | None           #: s; a longer interval resets the observers
    reference: bool
    frozen_velocity: list[int]  #: joints (kept indices) whose velocity is replaced by the backward difference
    findings: list[Finding]     #: plausibility findings
    report: ReadReport
    description: str | None
    kind: str
    messages: int
    complete: bool
    survey: Survey


def plan_record(path: str | Path, *, topic: str | None = None, joints: Sequence[str] | None = None,
                clock: str = "auto", max_gap: float | None = None, allow_truncated: bool = False) -> Plan:
    """Survey the record (twice when a bad-stamp prefix is dropped) and decide as the whole-record reader."""
    from ..plausibility import Finding

    path = Path(path)
    mode = check_clock(clock)
    max_gap = check_max_gap(max_gap)
    report = ReadReport(str(path))
    sv = survey(path, topic=topic, joints=joints, allow_truncated=allow_truncated, report=report)
    rows = sv.rows
    assert rows.names is not None
    main = rows.topic
    if rows.skipped:
        report.count("messages_without_joints", rows.skipped,
                     f"{main}: {rows.skipped} message(s) carry none of the joints {list(rows.names)} (first: "
                     f"message {rows.first_skipped}); skipped them")
    names = rows.names
    keep = np.arange(len(names))
    dead = ~np.logical_and.reduce(sv.alive)
    if joints is None and dead.any() and not dead.all():
        keep = np.flatnonzero(~dead)
        gone = [names[j] for j in np.flatnonzero(dead)]
        report.count("joints_not_finite", len(gone),
                     f"{main}: joints {gone} are NaN/Inf in every message (no such interface); left them out "
                     "(--joints chooses the joints)")
    # the clock (fto_fmi.logs.clock.choose_times, on the survey's marks)
    source, cut = "stamp", 0
    if mode == "log":
        source = "log"
    elif sv.n > 1 and not sv.stamps.any_nonzero:
        if mode == "auto":
            report.count(f"log_time_used:{main}", 1,
                         f"{main}: every header.stamp is zero; used the log time instead (--clock log)")
            source = "log"
    else:
        cut = sv.stamps.bad_prefix()
        if cut:
            report.count("stamp_prefix_dropped", cut,
                         f"{main}: the first {cut} message(s) have a zero or later-reset header.stamp (a node "
                         "publishing before its clock); dropped them (--clock log keeps them on the log time)")
        back = [k for k in sv.stamps.back if k > cut]
        if mode == "auto" and sv.n - cut > 1 and back and not [k for k in sv.logs.back if k > cut]:
            report.count(f"log_time_used:{main}", 1,
                         f"{main}: header.stamp goes backwards at message {back[0]}; used the log time instead "
                         "(--clock stamp refuses such a record)")
            source = "log"
    if cut:
        sv = survey(path, topic=topic, joints=joints, allow_truncated=allow_truncated, skip=cut,
                    report=ReadReport(str(path)))
    ck = sv.clocks[source]
    where = f"{path} {main}"
    record = f"message of {main}, index"
    reference = sv.truth and all(nm in rows.truth_names for nm in names)
    if sv.truth and not reference:
        missing = [nm for nm in names if nm not in rows.truth_names]
        report.count("reference_missing", 1, f"ground truth {GROUND_TRUTH_TOPIC} lacks joints {missing} "
                     f"(has {sorted(rows.truth_names)}); no reference torque")
    if ck.backwards is not None:
        k, t_k, t_prev = ck.backwards
        raise LogError(f"{where}: time goes backwards at {record} {k} (t={t_k:.9f} s after {t_prev:.9f} s); "
                       "fix the clock or crop the log")
    if ck.dups:
        k, t_k = ck.first_dup  # type: ignore[misc]
        report.count("duplicate_timestamps", ck.dups,
                     f"{ck.dups} {record}(s) repeat the previous timestamp (first at {record} {k}, t={t_k:.9f} s);"
                     " kept the first of each")
    assert ck.median is not None and sv.first is not None and ck.travel is not None
    median = ck.median.value()
    gap = max_gap if max_gap is not None else (None if median is None else GAP_PERIODS * median)
    n = ck.n - ck.dups
    first = tuple(a[keep] for a in sv.first)
    assert sv.q_min is not None and sv.q_max is not None and sv.q_peak is not None
    findings = findings_from_aggregates(
        n_rows=n, median_dt=median, span=(sv.q_max - sv.q_min)[keep], travel=ck.travel[keep],
        frozen=tuple(f[keep] for f in sv.frozen), first=first, peak=sv.q_peak[keep],
        names=[names[j] for j in keep], velocity_recorded=True)
    for f in findings:
        assert isinstance(f, Finding)
        if f.fatal:
            raise SampleError(f"{where}: {f.message}")
    frozen = [f.joint for f in findings if f.key == "velocity_frozen" and f.joint is not None]
    report.info.update({"topic": main, "messages": rows.messages, "decoder": rows.kind, "complete": rows.complete})
    t0 = ck.t0_ns
    assert t0 is not None
    return Plan(path, main, tuple(names[j] for j in keep), keep, source, cut, t0, n, median, gap, reference,
                frozen, findings, report, rows.description, rows.kind, rows.messages, rows.complete, sv)


@dataclass
class SampleChunk:
    """``rows`` consecutive samples of the record (the last chunk may be shorter): global index of the first
    ``start``; t [m] s (since the record's first sample), q/qd/tau/ref [m, n]; the input's header stamps and
    log times [m] ns; ``resets``: indices (into this chunk) where the observers start afresh (gaps)."""

    start: int
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    ref: np.ndarray | None
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    resets: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass
class _GapLog:
    """The gaps found so far: count, the :data:`~fto_fmi.logs.gaps.NAMED` longest (stable by index)."""

    count: int = 0
    longest: list[tuple[float, int, float]] = field(default_factory=list)  #: (−dt, index, t)

    def add(self, dts: np.ndarray, idx: np.ndarray, ts: np.ndarray) -> None:
        self.count += int(idx.size)
        self.longest += [(-float(d), int(i), float(t)) for d, i, t in zip(dts, idx, ts, strict=True)]
        self.longest = sorted(self.longest)[:NAMED]

    def warn(self, report: ReadReport, limit: float, period: float) -> None:
        """The counter and warning :func:`fto_fmi.logs.gaps.mark_gaps` gives."""
        if not self.count:
            return
        named = sorted(self.longest, key=lambda g: g[1])
        listing = ", ".join(f"{-d:.3f} s at t={t:.3f} s (sample {i})" for d, i, t in named)
        more = f" and {self.count - len(named)} more" if self.count > len(named) else ""
        report.count("gaps", self.count,
                     f"{self.count} gap(s) longer than {limit * 1e3:.3g} ms ({limit / period:.3g} sample periods; "
                     f"--max-gap): {listing}{more}; the observers and detectors start afresh after each")


def sample_chunks(plan: Plan, rows: int, *, allow_truncated: bool = False) -> Iterator[SampleChunk]:
    """The record as the whole-record reader gives it (:class:`Plan`'s decisions applied), ``rows`` samples at
    a time. Non-finite or implausibly large values raise as the reader would (the first one met). When the
    iterator is exhausted, ``plan.report`` holds the gaps' counter and warning."""
    if rows < 1:
        raise LogError(f"chunked read: rows must be >= 1, got {rows}")
    where, record = f"{plan.path} {plan.topic}", f"message of {plan.topic}, index"
    stream = _Rows(plan.path, plan.topic, None if plan.survey.rows.joints is None else plan.survey.rows.joints,
                   allow_truncated, ReadReport(str(plan.path)))
    aligner = _Aligner(plan.path, truth=plan.reference)
    keep = plan.keep
    gaps = _GapLog()
    pending: list[_Pending] = []
    n_pending = 0
    index = 0        # messages selected so far (before the cut)
    kept = 0         # samples emitted or pending (after the cut and duplicates)
    last_t: float | None = None
    last_q: np.ndarray | None = None
    frozen = plan.frozen_velocity
    start = 0
    for role, arrays in stream:
        if role == "truth" and not plan.reference:
            continue
        for st, lt, q, qd, tau, *ref in aligner.push(role, arrays if role == "truth" else arrays):
            k0 = index
            index += st.size
            if index <= plan.cut:
                continue
            lo = max(plan.cut - k0, 0)
            st, lt, q, qd, tau = st[lo:], lt[lo:], q[lo:, keep], qd[lo:, keep], tau[lo:, keep]
            r = ref[0][lo:, keep] if ref else None
            ns = st if plan.clock == "stamp" else lt
            t = (ns - plan.t0_ns).astype(np.float64) / 1e9
            msg0 = k0 + lo - plan.cut  # the reader's index of the first message here (after the cut)
            bad = _first_nonfinite([("t", t), ("position", q), ("velocity", qd), ("effort", tau),
                                    ("reference torque", r)])
            if bad is not None:
                raise SampleError(f"{where}: non-finite {bad[1]} (NaN or Inf) at {record} {msg0 + bad[0]}; "
                                  "clean or crop the record")
            for quantity, arr in (("time", t), ("position", q), ("velocity", qd), ("effort", tau),
                                  ("reference torque", r)):
                _magnitude(quantity, arr, where, record, msg0)
            dt = np.diff(np.concatenate([[t[0] - 1.0 if last_t is None else last_t], t]))
            fresh = dt != 0
            if not fresh.all():
                t, st, lt, q, qd, tau, dt = t[fresh], st[fresh], lt[fresh], q[fresh], qd[fresh], tau[fresh], dt[fresh]
                r = None if r is None else r[fresh]
            if t.size == 0:
                continue
            if last_t is None:
                dt[0] = 0.0
            resets = np.zeros(0, dtype=np.int64)
            if plan.gap is not None:
                big = np.flatnonzero(dt > plan.gap)
                if last_t is None:
                    big = big[big > 0]
                if big.size:
                    resets = big + kept
                    gaps.add(dt[big], resets, t[big])
            if frozen:
                qd = qd.copy()
                prev_q = q[:1, frozen] if last_q is None else last_q[None, frozen]
                prev_t = t[:1] if last_t is None else np.array([last_t])
                with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
                    qd[:, frozen] = np.diff(np.concatenate([prev_q, q[:, frozen]]), axis=0) / np.diff(
                        np.concatenate([prev_t, t]))[:, None]
                if last_t is None:
                    qd[0, frozen] = 0.0
            last_t, last_q = float(t[-1]), q[-1].copy()
            pending.append((t, q, qd, tau, r, st, lt, resets))
            n_pending += t.size
            kept += t.size
            while n_pending >= rows:
                chunk, pending, n_pending = _take(pending, rows, start)
                start += len(chunk)
                yield chunk
    aligner.finish()
    while n_pending:
        chunk, pending, n_pending = _take(pending, min(rows, n_pending), start)
        start += len(chunk)
        yield chunk
    if plan.gap is not None and plan.median_dt:
        gaps.warn(plan.report, plan.gap, plan.median_dt)


def _magnitude(quantity: str, arr: np.ndarray | None, where: str, record: str, offset: int) -> None:
    """:func:`~fto_fmi.logs.guard.check_magnitude` with the reader's message index (``offset`` + row)."""
    try:
        check_magnitude(quantity, arr, source=where, record="\0")
    except SampleError as exc:
        text = str(exc)
        head, _, tail = text.partition(" at \0 ")
        row, _, rest = tail.partition(" ")
        raise SampleError(f"{head} at {record} {offset + int(row)} {rest}") from None


#: A pending piece: t, q, qd, tau, ref (None: no reference), stamps, log times, resets (global indices).
_Pending = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray, np.ndarray,
                 np.ndarray]


def _take(pending: list[_Pending], m: int, start: int) -> tuple[SampleChunk, list[_Pending], int]:
    """The first ``m`` pending samples (global index ``start`` on) as a chunk; the rest (resets are global
    indices while pending)."""
    parts: list[tuple[np.ndarray | None, ...]] = []
    need = m
    rest = list(pending)
    while need:
        part = rest[0]
        size = part[0].size
        if size <= need:
            parts.append(part)
            rest.pop(0)
            need -= size
        else:
            cut = slice(0, need)
            parts.append(tuple(None if a is None else a[cut] for a in part[:7]) + (part[7],))
            rest[0] = cast(_Pending, tuple(None if a is None else a[need:] for a in part[:7]) + (part[7],))
            need = 0
    cols = [np.concatenate([p[i] for p in parts]) if parts[0][i] is not None else None  # type: ignore[misc]
            for i in range(7)]
    every = np.unique(np.concatenate([p[7] for p in parts]).astype(np.int64))  # type: ignore[misc]
    mine = every[every < start + m] - start
    rest = [p[:7] + (p[7][p[7] >= start + m],) for p in rest]
    # (the ignore: cols[i] is None only for the ref, i = 4, when the record has none)
    chunk = SampleChunk(start, cols[0], cols[1], cols[2], cols[3], cols[4], cols[5], cols[6],  # type: ignore[arg-type]
                        mine)
    return chunk, rest, sum(p[0].size for p in rest)
