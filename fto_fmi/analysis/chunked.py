"""One log analysed in chunks: memory bounded by the chunk, not the record (a 28 h, 10⁸-sample log at 1 kHz).

The record comes from :func:`fto_fmi.logs.mcap_chunks.sample_chunks` (the whole-record reader's decisions
taken on a survey pass first), ``rows`` samples at a time, and everything the in-memory path
(:func:`fto_fmi.analysis.compute.run_analysis`) computes on the whole record is carried from chunk to chunk:

- **observers**: the same streams (:func:`fto_fmi.pipeline.make_stream`; the C core keeps its state per
  sample), re-initialised at the gaps' resets;
- **detection**: the lead-in is buffered until the detector arms (thresholds from its noise, as
  :func:`fto_fmi.detect.detect`), then each joint's and level's hysteresis state and open event (onset,
  peak so far) is carried across chunk boundaries; the re-settling blank after a reset too;
- **scores**: RMSE and peak error as running sums and maxima outside the re-settling spans; the noise σ as a
  running mean and variance (Chan's update) on the quiet samples from ``t0 + 0.1 s`` on (the record's start,
  :func:`fto_fmi.metrics.residual_noise_std`); reference episodes with their open state; each episode's
  settling and release times from the running "last sample above" candidates (a decreasing stack), so the
  band, which needs the noise σ of the whole record, is applied at the end;
- **the lead-in checks** (model fit, lead-in noise, a lead-in that is not quiet) on the buffered lead-in;
- **outputs**: estimates.csv/.parquet and overlay.mcap are written as the chunks pass
  (:class:`~fto_fmi.analysis.sinks.tables.TableWriter`, :class:`~fto_fmi.analysis.sinks.overlay.OverlayWriter`,
  the same writers the in-memory path uses), events.csv, report.html and summary.json at the end. No figures:
  they need the whole series (a counted warning says so when they were asked for).

Floating-point sums run in another order than NumPy's pairwise ones: RMSE and σ agree with the in-memory path
to ~1e-12 relative; estimates, events, episodes, thresholds, counters and warnings are identical.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from ..detect import (
    LEVELS,
    DetectorConfig,
    Episode,
    Event,
    hysteresis_state,
    lead_in_disturbance,
    score_detection,
    thresholds_from_noise,
)
from ..detect import sort_key as event_order
from ..errors import FtoError
from ..pipeline import RESETTLE, build_observers, make_stream
from ..plausibility import model_fit, robot_label
from ..robots.select import joint_units, robot_from_args
from ..samples import JointSamples
from .compute import _finite, _level_score, _median, lead_in_noise
from .options import MAX_LISTED, AnalyzeOptions, default_backend
from .summary import (
    EpisodeSettling,
    JointSummary,
    LogSummary,
    ObserverSummary,
    ResetAt,
    Resets,
    RobotInfo,
)
from .summary import ReadReport as SummaryReadReport

if TYPE_CHECKING:  # the readers (mcap, cantools...) are imported on use
    from ..logs.mcap_chunks import Plan, SampleChunk
    from ..logs.report import ReadReport

#: Samples per chunk by default (a 7-DOF chunk of robot terms is ~50 MB at this size).
DEFAULT_ROWS = 1 << 16
#: bytes: an MCAP input from this size on is analysed in chunks when ``--chunked`` is ``auto`` (~10⁷
#: samples of a 2-DOF arm at ~100 B each; the in-memory path holds ~260 B per sample).
AUTO_BYTES = 1 << 30
#: Noise σ of the error is measured from this long after the record's first sample (s), as in-memory.
NOISE_START = 0.1
#: A disturbance-free sample is quiet this long after the reference was last non-zero (s).
QUIET_SETTLE = 0.1


def chunked_reason(source: Path | None, options: AnalyzeOptions) -> str | None:
    """Why ``options`` and the input cannot go the chunked way (None: they can)."""
    if source is None or not source.is_file() or source.suffix.lower() != ".mcap":
        return "the chunked analysis reads single MCAP files only"
    if options.start is not None or options.end is not None:
        return "the chunked analysis does not crop (--start, --end)"
    if options.joint_map is not None:
        return "the chunked analysis does not convert with a joint map"
    return None


def use_chunked(source: Path | None, options: AnalyzeOptions) -> bool:
    """Whether this input is analysed in chunks: ``options.chunked`` "always" (an input it cannot take is a
    one-line error), "never", or "auto": an MCAP file of :data:`AUTO_BYTES` or more that it can take."""
    mode = options.chunked
    if mode == "never":
        return False
    reason = chunked_reason(source, options)
    if mode == "always":
        if reason is not None:
            from ..logs.mcap_chunks import ChunkedUnsupported

            raise ChunkedUnsupported(f"{source}: --chunked always: {reason}; analyse it in memory (--in-memory)")
        return True
    return reason is None and source is not None and source.stat().st_size >= AUTO_BYTES


# ------------------------------------------------------------------ state carried across chunks

@dataclass
class _Running:
    """Running error statistics of one observer against the reference, per joint (N·m)."""

    n: int
    sumsq: np.ndarray = field(init=False)
    count: int = 0
    peak: np.ndarray = field(init=False)
    q_n: int = 0
    q_mean: np.ndarray = field(init=False)
    q_m2: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.sumsq = np.zeros(self.n)
        self.peak = np.full(self.n, -np.inf)
        self.q_mean = np.zeros(self.n)
        self.q_m2 = np.zeros(self.n)

    def add(self, err: np.ndarray, scored: np.ndarray, quiet: np.ndarray) -> None:
        e = err[scored]
        if e.shape[0]:
            self.sumsq += np.sum(e ** 2, axis=0)
            self.count += e.shape[0]
            self.peak = np.maximum(self.peak, np.abs(e).max(axis=0))
        e = err[quiet]
        m = e.shape[0]
        if m:
            mean = e.mean(axis=0)
            m2 = np.sum((e - mean) ** 2, axis=0)
            total = self.q_n + m
            delta = mean - self.q_mean
            self.q_mean = self.q_mean + delta * (m / total)
            self.q_m2 = self.q_m2 + m2 + delta ** 2 * (self.q_n * m / total)
            self.q_n = total

    def metrics(self) -> dict[str, list[float]]:
        with np.errstate(invalid="ignore", divide="ignore"):
            rmse = np.sqrt(self.sumsq / self.count) if self.count else np.full(self.n, np.nan)
            noise = np.sqrt(self.q_m2 / self.q_n) if self.q_n else np.full(self.n, np.nan)
        return {"rmse": rmse.tolist(), "peak_error": self.peak.tolist(), "noise_std": noise.tolist()}


class _Detector:
    """:func:`fto_fmi.detect.detect` over chunks: lead-in buffered until armed, then hysteresis carried."""

    def __init__(self, names: tuple[str, ...], config: DetectorConfig) -> None:
        self.names = names
        self.config = config
        self.t0: float | None = None
        self.armed = False
        self.off = False
        self.thresholds = None if config.thresholds is None else config.thresholds.for_joints(len(names))
        self.armed_at: float | None = None
        self._head: list[tuple[np.ndarray, ...]] = []
        #: onset index → (header stamp, log time) of the onset sample, ns (the overlay's event times)
        self.clock: dict[int, tuple[int, int]] = {}
        self._on = np.zeros((len(names), len(LEVELS)), dtype=bool)
        self._open: dict[tuple[int, int], list[float]] = {}  # (joint, level) → [onset t, onset k, |peak|, peak, t]
        self.events: list[Event] = []
        self.t_last = 0.0

    def feed(self, t: np.ndarray, x: np.ndarray, blank: np.ndarray, k0: int, clocks: tuple[np.ndarray, np.ndarray]
             ) -> None:
        """Take τ̂_ext [m, n] (N·m) at t [m] (s), samples k0.. of the record; ``blank``: re-settling;
        ``clocks``: their header stamps and log times (ns)."""
        if self.t0 is None:
            self.t0 = float(t[0])
        self.t_last = float(t[-1])
        if blank.any():
            x = np.where(blank[:, None], 0.0, x)
        if self.off:
            return
        if self.armed:
            self._scan(t, x, k0, clocks)
            return
        cfg = self.config
        if self.thresholds is not None:  # explicit: armed from the first sample
            self.armed, self.armed_at = True, float(t[0])
            self._scan(t, x, k0, clocks)
            return
        self._head.append((t, x, ~blank, clocks[0], clocks[1], np.array([k0])))
        if t[-1] < self.t0 + cfg.lead_in:
            return
        ht = np.concatenate([h[0] for h in self._head])
        hx = np.concatenate([h[1] for h in self._head])
        hq = np.concatenate([h[2] for h in self._head])
        hs = np.concatenate([h[3] for h in self._head])
        hl = np.concatenate([h[4] for h in self._head])
        base = int(self._head[0][5][0])
        self._head = []
        arm = int(np.searchsorted(ht, self.t0 + cfg.lead_in, side="left"))
        lead = hx[(ht >= self.t0 + cfg.skip) & (ht < self.t0 + cfg.lead_in) & hq]
        if lead.shape[0] < 2:
            self.off = True
            return
        self.thresholds = thresholds_from_noise(lead, cfg).for_joints(len(self.names))
        self.armed, self.armed_at = True, float(ht[arm])
        self._scan(ht[arm:], hx[arm:], base + arm, (hs[arm:], hl[arm:]))

    def _scan(self, t: np.ndarray, x: np.ndarray, k0: int, clocks: tuple[np.ndarray, np.ndarray]) -> None:
        thr = self.thresholds
        assert thr is not None
        ax = np.abs(x)
        for j, name in enumerate(self.names):
            col = ax[:, j]
            safe = np.where(np.isnan(col), -np.inf, col)
            for li, level in enumerate(LEVELS):
                lo, hi = thr.pair(level)
                was = bool(self._on[j, li])
                state = hysteresis_state(np.concatenate([[np.inf if was else -np.inf], col]), lo[j], hi[j])
                d = np.diff(state.astype(np.int8))
                changes = np.flatnonzero(d != 0).tolist()
                pos = 0
                for c in changes + [col.size]:
                    if was and c > pos:  # on over [pos, c): the peak so far
                        kp = pos + int(np.argmax(safe[pos:c]))
                        ev = self._open[(j, li)]
                        if safe[kp] > ev[2]:
                            ev[2:5] = [float(safe[kp]), float(x[kp, j]), float(t[kp])]
                    if c == col.size:
                        break
                    if d[c] == 1:
                        self._open[(j, li)] = [float(t[c]), k0 + c, -np.inf, 0.0, 0.0]
                        self.clock[k0 + c] = (int(clocks[0][c]), int(clocks[1][c]))
                        was = True
                    else:
                        o = self._open.pop((j, li))
                        self.events.append(Event(j, name, level, o[0], int(o[1]), o[3], o[4], float(t[c]), k0 + c))
                        was = False
                    pos = c
                self._on[j, li] = was

    def finish(self) -> tuple[list[Event], list[str]]:
        """Every event (open ones without an end), in :func:`fto_fmi.detect.sort_key` order; warnings."""
        if not self.armed:
            span = self.t_last - (self.t0 or 0.0)
            return [], [f"detection off: the record ({span:.3f} s) is shorter than the {self.config.lead_in} s "
                        "lead-in needed to measure noise; shorten the lead-in or give explicit thresholds"]
        for (j, li), o in self._open.items():
            self.events.append(Event(j, self.names[j], LEVELS[li], o[0], int(o[1]), o[3], o[4]))
        self._open = {}
        return sorted(self.events, key=event_order), []


class _LastAbove:
    """The samples of one window that may be "the last with |error| > band" for some band: a decreasing stack
    of (|error|, record index, time of the next sample) — :func:`fto_fmi.metrics.settling_time` for any band.
    One [k, 3] array (indices exact in float64 below 2⁵³), no instance dict: a 10⁸-sample log keeps some
    10⁵ of them until the noise σ, and so the band, is known."""

    __slots__ = ("end", "onset", "pts", "spilled")

    def __init__(self, onset: float) -> None:
        self.onset = onset
        self.end: int | None = None
        self.pts = np.zeros((0, 3))
        self.spilled: tuple[int, int] | None = None  #: (byte offset, rows) in the spill file

    def spill(self, fh: BinaryIO) -> None:
        """Move the candidates of this closed window to ``fh`` (a decaying error makes every sample of the
        settling a candidate: kept in memory they would grow with the record)."""
        pos = fh.seek(0, 2)
        fh.write(np.ascontiguousarray(self.pts, dtype="<f8").tobytes())
        self.spilled = (pos, int(self.pts.shape[0]))
        self.pts = np.zeros((0, 3))

    def load(self, fh: BinaryIO) -> None:
        """The candidates back from ``fh``."""
        if self.spilled is not None:
            fh.seek(self.spilled[0])
            self.pts = np.frombuffer(fh.read(self.spilled[1] * 24), dtype="<f8").reshape(-1, 3)
            self.spilled = None

    def push(self, err: np.ndarray, k0: int, t: np.ndarray, t_after: float) -> None:
        """|error| of samples k0.. at times t; ``t_after``: the time of the sample after the last (NaN: none)."""
        if err.size == 0:
            return
        e = np.where(np.isnan(err), -np.inf, err)
        later = np.concatenate([np.maximum.accumulate(e[::-1])[::-1][1:], [-np.inf]])
        rec = np.flatnonzero((e > later) & (e > -np.inf))
        nxt = np.concatenate([t[1:], [t_after]])
        new = np.column_stack([e[rec], (k0 + rec).astype(np.float64), nxt[rec]])
        self.pts = np.concatenate([self.pts[self.pts[:, 0] > e.max()], new])

    def prune(self, floor: float) -> None:
        """Forget the candidates at or below ``floor`` (N·m): the band will not be lower (it is at least
        ``settle_fraction`` · |episode peak|), so they can never be the last above it."""
        self.pts = np.ascontiguousarray(self.pts[self.pts[:, 0] > floor])

    def settling(self, band: float, fh: BinaryIO) -> float:
        """:func:`fto_fmi.metrics.settling_time` of the window with this band (N·m); candidates spilled to
        ``fh`` are read back for it and dropped again."""
        spilled = self.spilled
        self.load(fh)
        above = np.flatnonzero(self.pts[:, 0] > band)
        if spilled is not None:
            pts, self.pts, self.spilled = self.pts, np.zeros((0, 3)), spilled
        else:
            pts = self.pts
        if above.size == 0:
            return 0.0
        _err, idx, t_next = pts[int(above[-1])]
        assert self.end is not None
        return float("nan") if int(idx) == self.end - 1 else float(t_next - self.onset)


@dataclass
class _Episodes:
    """:func:`fto_fmi.detect.reference_episodes` over chunks, with each observer's settling windows."""

    n: int
    level: float
    observers: tuple[str, ...]
    fraction: float  #: settle_fraction: the settling band is at least this times |episode peak|
    floor: dict[int, float] = field(default_factory=dict)  #: joint → band floor of its last closed episode
    done: list[Episode] = field(default_factory=list)
    open: dict[int, list[float]] = field(default_factory=dict)  # joint → [onset t, onset k, |peak|, peak]
    on: np.ndarray = field(init=False)
    #: (observer, joint) → the window now filling: an episode's (settle) or the one after it (release)
    window: dict[tuple[str, int], _LastAbove] = field(default_factory=dict)
    #: (observer, onset index, joint) → (settle window, release window or None)
    windows: dict[tuple[str, int, int], list[_LastAbove | None]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.on = np.zeros(self.n, dtype=bool)
        self.spill: BinaryIO = tempfile.TemporaryFile(prefix="fto-settling.")  # noqa: SIM115 - closed in finish

    def feed(self, t: np.ndarray, ref: np.ndarray, resets: np.ndarray, k0: int, t_after: float,
             errors: dict[str, np.ndarray]) -> None:
        m = t.size
        is_reset = np.zeros(m, dtype=bool)
        is_reset[resets] = True
        for j in range(self.n):
            col = np.abs(ref[:, j])
            on = col > self.level
            prev = np.concatenate([[self.on[j]], on[:-1]])
            starts = on & (~prev | is_reset)
            stops = prev & (~on | is_reset)
            marks = np.flatnonzero(starts | stops).tolist()
            pos = 0
            for c in marks + [m]:
                if c > pos:
                    self._span(j, pos, c, col, ref, t, k0, t_after, errors)
                if c == m:
                    break
                if stops[c]:
                    self._close(j, c, t, k0)
                if starts[c]:
                    self._open(j, c, t, k0)
                pos = c
            self.on[j] = bool(on[-1])

    def _span(self, j: int, a: int, b: int, col: np.ndarray, ref: np.ndarray, t: np.ndarray, k0: int,
              t_after: float, errors: dict[str, np.ndarray]) -> None:
        """Samples [a, b) of the chunk, all inside one window of joint j."""
        if j in self.open:
            kp = a + int(np.argmax(col[a:b]))
            o = self.open[j]
            if col[kp] > o[2]:
                o[2:4] = [float(col[kp]), float(ref[kp, j])]
        after = t[b] if b < t.size else t_after
        for name in self.observers:
            w = self.window.get((name, j))
            if w is not None:
                w.push(errors[name][a:b, j], k0 + a, t[a:b], after)

    def _open(self, j: int, c: int, t: np.ndarray, k0: int) -> None:
        k = k0 + c
        self.open[j] = [float(t[c]), k, -np.inf, 0.0]
        for name in self.observers:
            w = self.window.get((name, j))
            if w is not None:
                w.end = k
                w.prune(self.floor.get(j, 0.0))  # the release window after the episode before
                w.spill(self.spill)
            settle = _LastAbove(float(t[c]))
            self.window[(name, j)] = settle
            self.windows[(name, k, j)] = [settle, None]

    def _close(self, j: int, c: int, t: np.ndarray, k0: int) -> None:
        k = k0 + c
        o = self.open.pop(j)
        self.done.append(Episode(j, o[0], float(t[c]), o[3], int(o[1]), k))
        self.floor[j] = self.fraction * abs(o[3])
        for name in self.observers:
            self.window[(name, j)].end = k
            self.window[(name, j)].prune(self.floor[j])
            self.window[(name, j)].spill(self.spill)
            release = _LastAbove(float(t[c]))
            self.window[(name, j)] = release
            self.windows[(name, int(o[1]), j)][1] = release

    def finish(self, n_samples: int) -> list[Episode]:
        for j, o in sorted(self.open.items()):
            self.done.append(Episode(j, o[0], None, o[3], int(o[1]), n_samples))
        self.open = {}
        for w in self.window.values():
            w.end = n_samples
        return sorted(self.done, key=lambda e: (e.onset_index, e.joint))


def _blank(t: np.ndarray, resets: np.ndarray, until: float) -> tuple[np.ndarray, float]:
    """[m] bool: the re-settling span (:data:`fto_fmi.pipeline.RESETTLE` s) after each reset, carried as
    ``until`` (s: the end of the span still open)."""
    ends = np.full(t.size, -np.inf)
    ends[resets] = t[resets] + RESETTLE
    ends = np.maximum(np.maximum.accumulate(ends), until)
    return t < ends, float(ends[-1]) if t.size else until


# ------------------------------------------------------------------ the analysis


@dataclass
class ChunkedResult:
    """What the chunked analysis leaves for the end-of-record sinks (events.csv, the report)."""

    detections: dict[str, object]
    summary: LogSummary


def analyze_chunked(source: Path, folder: Path, options: AnalyzeOptions, *, rows: int | None = None,
                    log: str | None = None, name: str = "", progress: Callable[[int], None] | None = None,
                    on_plan: Callable[[int], None] | None = None) -> tuple[ChunkedResult, list[str]]:
    """Analyse the MCAP ``source`` in chunks of ``rows`` samples (default ``options.chunk_rows``), writing
    estimates.csv/.parquet, overlay.mcap (per options) and events.csv into ``folder`` as the chunks pass;
    return the result (summary without ``outputs``) and the files written."""
    from ..detect import Detection
    from ..logs.mcap_chunks import plan_record, sample_chunks
    from ..observers import compute_terms
    from ..pipeline import check_joints
    from .sinks import events as events_sink
    from .sinks.overlay import FILE as OVERLAY_FILE
    from .sinks.overlay import OverlayWriter
    from .sinks.tables import TableWriter, estimate_columns

    rows = int(rows or options.chunk_rows)
    plan = plan_record(source, topic=options.topic, joints=options.joints,
                       clock=options.clock, max_gap=options.max_gap, allow_truncated=options.allow_truncated)
    if on_plan is not None:
        on_plan(plan.n)
    chunks = sample_chunks(plan, rows, allow_truncated=options.allow_truncated)
    first = next(chunks)
    meta: dict[str, object] = {} if plan.description is None else {"robot_description": plan.description}
    probe = JointSamples(first.t[:2], first.q[:2], first.qd[:2], first.tau[:2], plan.names, source=f"{source}",
                         meta=meta)
    robot = robot_from_args(options.robot, options.urdf, joint_names=options.joints, samples=probe,
                            params=options.robot_params)
    names = check_joints(robot, probe).joint_names
    order = [plan.names.index(nm) for nm in names]
    observers = build_observers({nm: options.params.get(nm, {}) for nm in options.observers}, robot.n)
    backend = options.backend or default_backend()
    from ..observers.discrete import check_max_step

    max_step = check_max_step(options.max_step)
    streams = [make_stream(obs, max_step, backend) for obs in observers]
    families = {obs.family for obs in observers}
    obs_names = tuple(obs.name for obs in observers)
    units = dict(zip(names, joint_units(robot), strict=True))
    has_ref = plan.reference
    detectors = {nm: _Detector(names, options.detection) for nm in obs_names}
    running = {nm: _Running(robot.n) for nm in obs_names} if has_ref else {}
    episodes = _Episodes(robot.n, options.ref_level, obs_names, options.settle_fraction) if has_ref else None
    lead_until: float | None = None
    head: list[tuple[np.ndarray, dict[str, np.ndarray], np.ndarray | None]] = []
    resets_at: list[ResetAt] = []
    n_resets = 0
    blank_until = -np.inf
    last_on = -np.inf
    t0 = float(first.t[0])
    n_total = 0
    t_last = t0
    cols = estimate_columns(first.t[:0], names, units, {nm: np.zeros((0, robot.n)) for nm in obs_names},
                            np.zeros((0, robot.n)) if has_ref else None)
    files: list[str] = []
    pool = ThreadPoolExecutor(len(streams)) if backend == "core" and len(streams) > 1 else None
    try:
        with TableWriter(folder, list(cols), options.parquet, options.csv) as tables:
            overlay = OverlayWriter(folder / OVERLAY_FILE) if options.overlay else None
            try:
                if overlay is not None:
                    overlay.copy_input(source, allow_truncated=options.allow_truncated,
                                       truncated=not plan.complete)
                chunk: SampleChunk | None = first
                while chunk is not None:
                    q, qd, tau = chunk.q[:, order], chunk.qd[:, order], chunk.tau[:, order]
                    ref = None if chunk.ref is None else chunk.ref[:, order]
                    block = JointSamples(chunk.t, q, qd, tau, names, ref, source=str(source))
                    m = len(chunk)
                    est = {nm: np.empty((m, robot.n)) for nm in obs_names}
                    bounds = sorted({0, m, *chunk.resets.tolist()})
                    reset_set = set(chunk.resets.tolist())
                    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                        if a in reset_set:
                            for st in streams:
                                st.reset()
                        terms = compute_terms(robot, block.take(slice(a, b)), families)
                        runs = (pool.map(lambda s: s.run(terms), streams) if pool is not None  # noqa: B023
                                else (s.run(terms) for s in streams))
                        for nm, out in zip(obs_names, list(runs), strict=True):
                            est[nm][a:b] = out
                    k0 = chunk.start
                    t = chunk.t
                    n_resets += chunk.resets.size
                    if len(resets_at) < MAX_LISTED:
                        resets_at += [ResetAt(float(t[i]), int(k0 + i)) for i in chunk.resets.tolist()[:MAX_LISTED]]
                    blank, blank_until = _blank(t, chunk.resets, blank_until)
                    for nm in obs_names:
                        detectors[nm].feed(t, est[nm], blank, k0, (chunk.stamp_ns, chunk.log_ns))
                    if lead_until is None:
                        lead_until = t0 + options.detection.lead_in
                    if t[0] < lead_until:
                        head.append((t, est, ref))
                    if ref is not None and episodes is not None:
                        active = np.any(ref != 0.0, axis=1)
                        on_t = np.maximum(np.maximum.accumulate(np.where(active, t, -np.inf)), last_on)
                        last_on = float(on_t[-1])
                        quiet = ~active & ((t - on_t) >= QUIET_SETTLE) & (t >= t0 + NOISE_START)
                        errors = {nm: est[nm] - ref for nm in obs_names}
                        for nm in obs_names:
                            running[nm].add(errors[nm], ~blank, quiet)
                        nxt = next(chunks, None)
                        after = float(nxt.t[0]) if nxt is not None else float("nan")
                        episodes.feed(t, ref, chunk.resets, k0, after, {nm: np.abs(e) for nm, e in errors.items()})
                    else:
                        nxt = next(chunks, None)
                    tables.write(estimate_columns(t, names, units, est, ref))
                    if overlay is not None:
                        overlay.estimates(names, chunk.stamp_ns, chunk.log_ns, est)
                    n_total += m
                    t_last = float(t[-1])
                    if progress is not None:
                        progress(m)
                    chunk = nxt
                detections: dict[str, Detection] = {}
                loud = 0.0
                ht = np.concatenate([h[0] for h in head])
                href = None if not has_ref else np.concatenate([h[2] for h in head])  # type: ignore[misc]
                hest = {nm: np.concatenate([h[1][nm] for h in head]) for nm in obs_names}
                if href is not None:
                    loud = lead_in_disturbance(ht, href, options.detection)
                for nm in obs_names:
                    evs, warns = detectors[nm].finish()
                    det = detectors[nm]
                    if loud > options.ref_level:
                        warns.append(
                            f"the {options.detection.lead_in:g} s lead-in is not quiet (reference torque up to "
                            f"{loud:.3g} N·m): thresholds measured on it are too high; start the analysis on a "
                            "quiet span (--start, --lead-in) or give --contact and --collision")
                    detections[nm] = Detection(evs, det.thresholds if det.armed else None,
                                               det.armed_at if det.armed else None, warns)
                if overlay is not None:
                    listed = sorted(((nm, ev) for nm, d in detections.items() for ev in d.events),
                                    key=lambda item: (item[1].onset_index, item[0]))
                    overlay.finish([(nm, ev, *detectors[nm].clock[ev.onset_index]) for nm, ev in listed],
                                   {obs.name: obs.describe() for obs in observers},
                                   {nm: d.thresholds.describe(names) if d.thresholds is not None else None
                                    for nm, d in detections.items()}, backend)
                    overlay = None
            except BaseException:
                if overlay is not None:
                    overlay.writer.abort()
                raise
        files += tables.files
    finally:
        if pool is not None:
            pool.shutdown()
    result = ChunkedResult(dict(detections), _summary(
        plan, options, robot, observers, names, units, detections, running, episodes, n_total, t0, t_last,
        n_resets, resets_at, ht, hest, href, backend, log, name, str(source)))
    files += events_sink.write(result, folder, None)  # type: ignore[arg-type]
    if options.overlay:
        files.append(OVERLAY_FILE)
    return result, files


def _summary(plan: Plan, options: AnalyzeOptions, robot: object, observers: list, names: tuple[str, ...],
             units: dict[str, str], detections: dict, running: dict[str, _Running], episodes: _Episodes | None,
             n_total: int, t0: float, t_last: float, n_resets: int, resets_at: list[ResetAt],
             ht: np.ndarray, hest: dict[str, np.ndarray], href: np.ndarray | None, backend: str,
             log: str | None, name: str, source: str) -> LogSummary:
    """The summary :func:`fto_fmi.analysis.compute.run_analysis` gives, from the carried state."""
    eps = episodes.finish(n_total) if episodes is not None else []
    per_observer: dict[str, ObserverSummary] = {}
    for obs in observers:
        det = detections[obs.name]
        scores = score_detection(det.events, eps, names, options.grace) if href is not None else None
        floors = lead_in_noise(ht, hest[obs.name], options)
        metrics = running[obs.name].metrics() if href is not None else None
        joints: dict[str, JointSummary] = {}
        for j, jn in enumerate(names):
            entry = JointSummary(
                events={lvl: sum(1 for e in det.events if e.joint == j and e.level == lvl) for lvl in LEVELS},
                lead_in_noise=floors[j])
            if metrics is not None and scores is not None and episodes is not None:
                sigma = float(metrics["noise_std"][j])
                entry.rmse, entry.peak_error, entry.noise_std = (metrics["rmse"][j], metrics["peak_error"][j],
                                                                 _finite(sigma))
                settles = []
                for ep in (e for e in eps if e.joint == j):
                    band = max(options.settle_fraction * abs(ep.peak),
                               options.settle_sigmas * (sigma if math.isfinite(sigma) else 0.0))
                    settle_w, release_w = episodes.windows[(obs.name, ep.onset_index, j)]
                    assert settle_w is not None
                    release = None
                    if ep.end is not None:
                        release = 0.0 if release_w is None else _finite(release_w.settling(band, episodes.spill))
                    settles.append(EpisodeSettling(ep.onset, ep.end, ep.peak,
                                                   _finite(settle_w.settling(band, episodes.spill)),
                                                   release, band))
                entry.settling_time_median = _median([x.settling_time for x in settles])
                entry.release_time_median = _median([x.release_time for x in settles])
                entry.episodes = settles[:MAX_LISTED]
                entry.detection = {lvl: _level_score(d) for lvl, d in scores[jn].items()}
            joints[jn] = entry
        per_observer[obs.name] = ObserverSummary(
            params=dict(obs.describe()),
            thresholds=det.thresholds.describe(names) if det.thresholds is not None else None,
            armed_at=det.armed_at, warnings=det.warnings, joints=joints, events_total=len(det.events),
            events=[e.to_dict() for e in det.events[:MAX_LISTED]])
    if episodes is not None:
        episodes.spill.close()
    fit = model_fit(ht, {observers[0].name: hest[observers[0].name]} if observers else {}, href, names,
                    options.detection.lead_in, options.detection.skip)
    report = _final_report(plan, options)
    return LogSummary(
        log=log, name=name, source=f"{source} {plan.topic}", samples=n_total, joints=list(names), units=units,
        resets=Resets(count=n_resets, resettle_s=RESETTLE, at=resets_at[:MAX_LISTED],
                      scores="observers re-initialised at each reset; the re-settling span after it is left out "
                             "of RMSE, peak error and detection; a reference episode on across a reset is "
                             "scored as two (the fresh detector must find it again)"),
        time_span=[t0, t_last], rate_hz=float(1.0 / plan.median_dt) if plan.median_dt else None,
        robot=RobotInfo(class_=type(robot).__name__, joints=list(robot.joint_names),  # type: ignore[attr-defined]
                        preset=options.robot, urdf=options.urdf,
                        model=robot_label(robot, options.robot, options.urdf,
                                          bool(plan.description) and options.robot is None and options.urdf is None)),
        model_fit=fit.describe() if fit is not None else None,
        backend=backend, reference=href is not None, reference_episodes_total=len(eps),
        reference_episodes=[asdict(e) for e in eps[:MAX_LISTED]],
        read_report=SummaryReadReport(counters=dict(sorted(report.counters.items())), warnings=list(report.warnings),
                                      source=report.source, info=dict(report.info)),
        observers=per_observer)


def _final_report(plan: Plan, options: AnalyzeOptions) -> ReadReport:
    """The reader's report with the plausibility findings as :func:`fto_fmi.plausibility.check_record` adds
    them (after the gaps), and the figures left out when they were asked for."""
    from ..logs.velocity import FILTER_DESCRIPTION

    rep = plan.report
    counts: dict[str, int] = {}
    for f in plan.findings:
        counts[f.key] = counts.get(f.key, 0) + 1  # type: ignore[attr-defined]
    for f in plan.findings:
        key, message = f.key, f.message  # type: ignore[attr-defined]
        if key not in rep.counters:
            rep.count(key, counts[key])
        rep.warn(message + ("; derived it from position instead" if key == "velocity_frozen" else ""))
    if plan.frozen_velocity:
        rep.info["velocity_replaced"] = [plan.names[j] for j in plan.frozen_velocity]
        rep.info.setdefault("velocity_filter", FILTER_DESCRIPTION)
    if options.plots:
        rep.count("figures_left_out", 1, "analysed in chunks (a long record): no figures (they need the whole "
                  "series in memory); --in-memory draws them")
    return rep


__all__ = ["AUTO_BYTES", "DEFAULT_ROWS", "ChunkedResult", "FtoError", "analyze_chunked", "chunked_reason",
           "use_chunked"]
