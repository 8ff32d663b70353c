"""One log's computed analysis: read → :func:`fto_fmi.pipeline.estimate` → detection → scores → summary.

Nothing is written here (see :mod:`fto_fmi.analysis.sinks`). Times in s, torques in N·m.
"""

from __future__ import annotations

import contextvars
import math
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..detect import (
    MAD_TO_STD,
    Detection,
    Episode,
    detect,
    lead_in_disturbance,
    lead_span,
    reference_episodes,
    score_detection,
)
from ..metrics import settling_times
from ..pipeline import RESETTLE, Estimates, build_observers, estimate, resettle_mask
from ..plausibility import check_record, model_fit, robot_label
from ..robots.select import joint_units, robot_from_args
from ..samples import JointSamples
from .options import MAX_LISTED, AnalyzeOptions, Progress, default_backend
from .summary import (
    EpisodeSettling,
    JointSummary,
    LevelScore,
    LogSummary,
    ObserverSummary,
    ReadReport,
    ResetAt,
    Resets,
    RobotInfo,
)


@dataclass
class Analysis:
    """The computed part of one log's analysis (nothing written yet)."""

    estimates: Estimates
    detections: dict[str, Detection]
    episodes: list[Episode]
    summary: LogSummary

    @property
    def samples(self) -> JointSamples:
        """The analysed samples (cropped, joints in the robot's order)."""
        return self.estimates.samples


def without_joint_states(analysis: Analysis) -> Analysis:
    """The same analysis whose samples no longer hold the measured joint states q, qd, τ (three [N, n]
    arrays: 46 MB at 10^6 samples of 2 joints), for a caller that writes outputs needing none of them
    (every sink reads t, the estimates, the reference, the events and the summary; only an overlay that
    does not copy its input raw writes q, qd, τ) and holds no other reference to the samples: their
    memory is returned before the sinks run. In their place are read-only [0, n] arrays, so a late reader
    fails on the shape instead of reading stale values. ``analysis`` itself is not changed."""
    s = analysis.samples
    gone = np.empty((0, s.n_joints))
    gone.flags.writeable = False
    # the record's checked t, reference and metadata as they are (JointSamples' own copy without re-checks)
    samples = s._derived(q=gone, qd=gone, tau=gone)
    est = analysis.estimates
    estimates = Estimates(samples, est.tau_ext, est.params, est.metrics)
    return Analysis(estimates, analysis.detections, analysis.episodes, analysis.summary)


#: Observers detected and scored at once (each holds ~35 MB of [N] arrays at 10^6 samples: 3 at once raised
#: the peak RSS by ~70 MB, 2 by about half that, for most of the wall gain on 2 cores).
DETECT_THREADS = 2

#: Whether :func:`run_analysis` uses threads when not told (see :func:`one_thread_each`).
_THREADS: contextvars.ContextVar[bool] = contextvars.ContextVar("fto_compute_threads", default=True)


@contextmanager
def one_thread_each() -> Iterator[None]:
    """Inside: :func:`run_analysis` runs its observers, detection and scores one after the other unless told
    otherwise — what a batch worker wants, whose cores the other workers keep busy (threads there only add
    switches between them: a worker's task thread waited ~70 ms per 20 000-sample log on its compute threads),
    and reads its logs without read threads (:func:`fto_fmi.logs.read_threads.reads_in_line`). For the
    calling thread only (context variables)."""
    from ..logs.read_threads import reads_in_line

    token = _THREADS.set(False)
    try:
        with reads_in_line():  # nor read threads (the chunks decompressed in line)
            yield
    finally:
        _THREADS.reset(token)


def read_samples(path: str | Path, options: AnalyzeOptions) -> JointSamples:
    """The log's joint samples (any supported format; a local path or an fsspec URL), cropped to
    [start, end] s."""
    from ..logs import open_log  # imported on use: the readers pull in mcap / can / cantools

    can_options: dict[str, Any] = {} if options.rate is None else {"period": 1.0 / options.rate}
    samples = open_log(str(path), topic=options.topic, joint_map=options.joint_map, dbc=options.dbc,
                       allow_truncated=options.allow_truncated, joints=options.joints,
                       clock=None if options.clock == "auto" else options.clock, max_gap=options.max_gap,
                       **can_options)
    if options.start is not None or options.end is not None:
        samples = samples.crop(options.start, options.end)
    return check_record(samples)


def read_report_dict(samples: JointSamples) -> dict[str, object]:
    """The reader's counters and warnings (``meta["read_report"]``) as JSON-ready data."""
    rep = samples.meta.get("read_report")
    if rep is None:
        return {"counters": {}, "warnings": []}
    as_dict = getattr(rep, "as_dict", None)
    return dict(as_dict()) if callable(as_dict) else dict(rep)  # type: ignore[call-overload]


def read_report(samples: JointSamples) -> ReadReport:
    """The reader's counters and warnings, typed."""
    d = read_report_dict(samples)
    counters = d.get("counters")
    warnings = d.get("warnings")
    info = d.get("info")
    source = d.get("source")
    return ReadReport(counters=dict(counters) if isinstance(counters, dict) else {},
                      warnings=[str(w) for w in warnings] if isinstance(warnings, list) else [],
                      source=str(source) if source is not None else None,
                      info=dict(info) if isinstance(info, dict) else None)


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _median(values: Sequence[float | None]) -> float | None:
    """Median of the known values (None when there are none)."""
    known = [v for v in values if v is not None]
    return float(np.median(known)) if known else None


def _joint_settling(est: np.ndarray, ref: np.ndarray, t: np.ndarray, eps: Sequence[Episode], bands: Sequence[float]
                    ) -> list[EpisodeSettling]:
    """Settling of one joint's episodes (sorted by onset): after each onset (inside the episode) and
    after its end (before the next onset): :func:`~fto_fmi.metrics.settling_times` of the windows
    [onset, end) and [end, next onset), est/ref [N] of the joint (N·m), bands per episode (N·m)."""
    n = len(eps)
    if n == 0:
        return []
    onsets = np.array([ep.onset_index for ep in eps], dtype=np.int64)
    ends = np.array([ep.end_index for ep in eps], dtype=np.int64)
    nxt = np.append(onsets[1:], t.size)
    # interleaved: settle window i, then release window i (the release window is empty when the episode
    # is on at the record's end: its end_index is N)
    starts = np.ravel(np.column_stack([onsets, ends]))
    stops = np.ravel(np.column_stack([ends, np.maximum(nxt, ends)]))
    times = settling_times(est, ref, t, starts, stops, np.repeat(np.asarray(bands, dtype=np.float64), 2))
    out = []
    for i, ep in enumerate(eps):
        release = _finite(float(times[2 * i + 1])) if ep.end is not None else None
        out.append(EpisodeSettling(ep.onset, ep.end, ep.peak, _finite(float(times[2 * i])), release, bands[i]))
    return out


def lead_in_noise(t: np.ndarray, tau: np.ndarray, options: AnalyzeOptions) -> list[float | None]:
    """Robust σ (1.4826·MAD, N·m) per joint of τ̂_ext on the detector's lead-in [t0 + skip, t0 + lead_in)
    (None with fewer than 2 samples there): the noise floor, with or without a reference."""
    cfg = options.detection
    lead = tau[lead_span(t, cfg.skip, cfg.lead_in)]
    if lead.shape[0] < 2:
        return [None] * tau.shape[1]
    with np.errstate(invalid="ignore"):
        sigma = MAD_TO_STD * np.median(np.abs(lead - np.median(lead, axis=0)), axis=0)
    return [_finite(float(s)) for s in sigma]


def _optional_float(value: object) -> float | None:
    return None if value is None else float(value)  # type: ignore[arg-type]


def _level_score(d: dict[str, object]) -> LevelScore:
    """The :class:`LevelScore` of one :func:`score_detection` entry, its delays cut at MAX_LISTED (the
    other figures cover all); built field by field (``from_json_data`` resolves the type hints per call:
    ~15 ms each)."""
    delays = d.get("delays")
    listed = [_optional_float(x) for x in delays[:MAX_LISTED]] if isinstance(delays, list) else []
    return LevelScore(episodes=int(d["episodes"]), detected=int(d["detected"]),  # type: ignore[call-overload]
                      missed=int(d["missed"]), false_alarms=int(d["false_alarms"]),  # type: ignore[call-overload]
                      delays=listed, mean_delay=_optional_float(d["mean_delay"]),
                      median_delay=_optional_float(d["median_delay"]), max_delay=_optional_float(d["max_delay"]))


def _observer_summary(obs_name: str, est: Estimates, episodes: list[Episode], options: AnalyzeOptions,
                      loud: float, blank: np.ndarray) -> tuple[Detection, ObserverSummary]:
    """Detection and scores of one observer's estimate (``loud``: the largest reference torque in the
    lead-in, N·m; ``blank``: the re-settling samples after resets)."""
    s = est.samples
    names = s.joint_names
    ref = s.tau_ext_ref
    tau = est.tau_ext[obs_name]
    det = detect(s.t, tau, names, options.detection, blank=blank)
    if loud > options.ref_level:
        det.warnings.append(
            f"the {options.detection.lead_in:g} s lead-in is not quiet (reference torque up to {loud:.3g} N·m): "
            "thresholds measured on it are too high; start the analysis on a quiet span (--start, --lead-in) "
            "or give --contact and --collision"
        )
    scores = score_detection(det.events, episodes, names, options.grace) if ref is not None else None
    floors = lead_in_noise(s.t, tau, options)
    joints: dict[str, JointSummary] = {}
    for j, jn in enumerate(names):
        entry = JointSummary(
            events={lvl: sum(1 for e in det.events if e.joint == j and e.level == lvl)
                    for lvl in ("contact", "collision")},
            lead_in_noise=floors[j])
        if ref is not None and scores is not None:
            m = est.metrics[obs_name]
            sigma = float(m["noise_std"][j])
            entry.rmse, entry.peak_error, entry.noise_std = m["rmse"][j], m["peak_error"][j], _finite(sigma)
            eps_j = [e for e in episodes if e.joint == j]
            bands = [max(options.settle_fraction * abs(ep.peak),
                         options.settle_sigmas * (sigma if math.isfinite(sigma) else 0.0)) for ep in eps_j]
            settles = _joint_settling(tau[:, j], ref[:, j], s.t, eps_j, bands)
            entry.settling_time_median = _median([x.settling_time for x in settles])
            entry.release_time_median = _median([x.release_time for x in settles])
            entry.episodes = settles[:MAX_LISTED]
            entry.detection = {lvl: _level_score(d) for lvl, d in scores[jn].items()}
        joints[jn] = entry
    return det, ObserverSummary(
        params=dict(est.params[obs_name]),
        thresholds=det.thresholds.describe(names) if det.thresholds is not None else None,
        armed_at=det.armed_at, warnings=det.warnings, joints=joints, events_total=len(det.events),
        events=[e.to_dict() for e in det.events[:MAX_LISTED]])


def run_analysis(samples: JointSamples, options: AnalyzeOptions, progress: Progress | None = None,
                 log: str | None = None, name: str = "", threads: bool | None = None) -> Analysis:
    """Estimate with every observer, detect, score: the summary of one record (nothing written).

    ``log`` and ``name`` are what the summary records as the input and its output folder name;
    ``threads``: the observers, and then each observer's detection and scores, side by side in threads
    (see :func:`~fto_fmi.pipeline.estimate`); False: one after the other; None: True, except inside
    :func:`one_thread_each`. The same summary either way."""
    if threads is None:
        threads = _THREADS.get()
    robot = robot_from_args(options.robot, options.urdf, joint_names=options.joints, samples=samples,
                            params=options.robot_params)
    observers = build_observers({nm: options.params.get(nm, {}) for nm in options.observers}, robot.n)
    backend = options.backend or default_backend()
    est = estimate(samples, robot, observers, backend=backend, max_step=options.max_step, progress=progress,
                   threads=threads)
    s = est.samples
    names = s.joint_names
    ref = s.tau_ext_ref
    resets = s.reset_indices().tolist()
    episodes = reference_episodes(s.t, ref, options.ref_level, resets) if ref is not None else []
    loud = lead_in_disturbance(s.t, ref, options.detection) if ref is not None else 0.0
    blank = resettle_mask(s)

    def one(obs_name: str) -> tuple[Detection, ObserverSummary]:
        return _observer_summary(obs_name, est, episodes, options, loud, blank)

    # one thread per observer: NumPy releases the GIL in the long array operations, and each observer's
    # detection and scores are its own (the same numbers as one after the other); in the observers' order
    names_in_order = list(est.tau_ext)
    if threads and len(names_in_order) > 1:
        with ThreadPoolExecutor(min(len(names_in_order), DETECT_THREADS), thread_name_prefix="fto-detect") as pool:
            done = list(pool.map(one, names_in_order))
    else:
        done = [one(nm) for nm in names_in_order]
    detections = {nm: det for nm, (det, _) in zip(names_in_order, done, strict=True)}
    per_observer = {nm: summ for nm, (_, summ) in zip(names_in_order, done, strict=True)}
    fit = model_fit(s.t, est.tau_ext, ref, names, options.detection.lead_in, options.detection.skip)
    dt = np.diff(s.t)
    summary = LogSummary(
        log=log, name=name, source=s.source, samples=len(s), joints=list(names),
        units=dict(zip(names, joint_units(robot), strict=True)),
        resets=Resets(count=len(resets), resettle_s=RESETTLE,
                      at=[ResetAt(float(s.t[i]), int(i)) for i in resets[:MAX_LISTED]],
                      scores="observers re-initialised at each reset; the re-settling span after it is left out "
                             "of RMSE, peak error and detection; a reference episode on across a reset is "
                             "scored as two (the fresh detector must find it again)"),
        time_span=[float(s.t[0]), float(s.t[-1])],
        rate_hz=float(1.0 / np.median(dt)) if dt.size else None,
        robot=RobotInfo(class_=type(robot).__name__, joints=list(robot.joint_names), preset=options.robot,
                        urdf=options.urdf,
                        model=robot_label(robot, options.robot, options.urdf,
                                          bool(samples.meta.get("robot_description"))
                                          and options.robot is None and options.urdf is None)),
        model_fit=fit.describe() if fit is not None else None,
        backend=backend, reference=ref is not None, reference_episodes_total=len(episodes),
        reference_episodes=[asdict(e) for e in episodes[:MAX_LISTED]],
        read_report=read_report(s), observers=per_observer)
    return Analysis(est, detections, episodes, summary)
