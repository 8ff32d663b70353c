"""Collision detection on an external-torque estimate τ̂_ext [N, n] (N·m): thresholds, hysteresis, events.

Two levels per joint, Franka-style: **contact** (lower thresholds) and **collision** (higher ones). Each
level of each joint is a hysteresis comparator on |τ̂_ext|: it switches on at the first sample with
``|τ̂| > upper`` and off at the first sample with ``|τ̂| < lower`` (``lower <= upper``); in between it keeps
its state. Every on-period is an :class:`Event` (joint, level, onset, peak, end), so a collision shows as a
contact event with a collision event nested in it. Per-joint events also isolate the joint that was hit.

Thresholds are explicit per joint (N·m) or derived from the estimate's noise on a quiet lead-in: with the
median ``m`` and the robust standard deviation ``σ = 1.4826 · MAD`` of τ̂ on ``[t0 + skip, t0 + lead_in)``,
``upper = max(|m| + k · σ, floor)`` and ``lower = hysteresis · upper``. Noise-derived thresholds arm the
detector only from ``t0 + lead_in`` on (no events before: the lead-in must be quiet).

:func:`detect` is the batch form over whole arrays; :class:`Detector` is its streaming twin
(``feed(t, τ̂)`` per sample) and finds exactly the same events. :func:`reference_episodes` and
:func:`score_detection` turn a ground-truth τ_ext into detection delays, misses and false alarms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from .errors import ParameterError, SampleError

#: The detection levels, lowest first.
LEVELS: tuple[str, ...] = ("contact", "collision")

#: Robust standard deviation from the median absolute deviation (Gaussian consistency factor).
MAD_TO_STD = 1.4826


def _per_joint(name: str, value: float | Sequence[float] | np.ndarray, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.size == 1:  # one value (a scalar or a list of one, as "--contact 1.5" parses): every joint
        arr = np.full(n, float(arr.reshape(-1)[0]))
    if arr.shape != (n,):
        raise ParameterError(f"detection: {name} needs 1 or {n} values (one per joint), got {arr.size}")
    if not np.isfinite(arr).all() or (arr <= 0).any():
        raise ParameterError(f"detection: {name} must be finite and > 0 N·m, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Thresholds:
    """Per-joint thresholds on |τ̂_ext| in N·m: enter a level above ``upper``, leave it below ``lower``."""

    contact_upper: np.ndarray
    contact_lower: np.ndarray
    collision_upper: np.ndarray
    collision_lower: np.ndarray
    origin: str = "explicit"

    def __post_init__(self) -> None:
        n = np.asarray(self.contact_upper).size
        for key in ("contact_upper", "contact_lower", "collision_upper", "collision_lower"):
            object.__setattr__(self, key, _per_joint(key, getattr(self, key), n))
        for level in LEVELS:
            lo, hi = self.pair(level)
            if (lo > hi).any():
                raise ParameterError(f"detection: {level} lower threshold {lo.tolist()} N·m exceeds its "
                                     f"upper threshold {hi.tolist()} N·m; make lower <= upper")
        if (self.contact_upper > self.collision_upper).any():
            raise ParameterError(f"detection: contact threshold {self.contact_upper.tolist()} N·m exceeds "
                                 f"the collision threshold {self.collision_upper.tolist()} N·m; "
                                 "contact must be lower")

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.contact_upper.size)

    def pair(self, level: str) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) thresholds of ``level``, N·m, one per joint."""
        if level == "contact":
            return self.contact_lower, self.contact_upper
        if level == "collision":
            return self.collision_lower, self.collision_upper
        raise ParameterError(f"detection: unknown level {level!r}; choose from {', '.join(LEVELS)}")

    @classmethod
    def explicit(cls, n: int, contact: float | Sequence[float], collision: float | Sequence[float],
                 hysteresis: float = 0.5) -> Thresholds:
        """Upper thresholds given per joint (N·m, one value or n); lower = ``hysteresis`` · upper."""
        _check_hysteresis(hysteresis)
        up_c = _per_joint("contact threshold", contact, n)
        up_x = _per_joint("collision threshold", collision, n)
        return cls(up_c, hysteresis * up_c, up_x, hysteresis * up_x, origin="explicit")

    def for_joints(self, n: int) -> Thresholds:
        """These thresholds for n joints: one-joint thresholds apply to every joint; else n must match."""
        if self.n == n:
            return self
        if self.n == 1:
            def full(a: np.ndarray) -> np.ndarray:
                return np.full(n, float(a[0]))
            return Thresholds(full(self.contact_upper), full(self.contact_lower), full(self.collision_upper),
                              full(self.collision_lower), origin=self.origin)
        raise ParameterError(f"detection: thresholds given for {self.n} joints, the record has {n}; "
                             "give one value or one per joint")

    def describe(self, joint_names: Sequence[str] | None = None) -> dict[str, object]:
        """JSON-ready thresholds (N·m), by joint name when given."""
        names = list(joint_names) if joint_names is not None else [str(j) for j in range(self.n)]
        out: dict[str, object] = {"origin": self.origin, "unit": "N·m"}
        for level in LEVELS:
            lo, hi = self.pair(level)
            out[level] = {nm: {"upper": float(hi[j]), "lower": float(lo[j])} for j, nm in enumerate(names)}
        return out


def _check_hysteresis(hysteresis: float) -> None:
    if not (np.isfinite(hysteresis) and 0 < hysteresis <= 1):
        raise ParameterError(f"detection: hysteresis (lower/upper) must be in (0, 1], got {hysteresis}")


@dataclass(frozen=True)
class DetectorConfig:
    """How thresholds are found: explicit ``thresholds``, or from the noise on a lead-in (times in s).

    ``k_contact``/``k_collision``: multiples of the robust noise σ; ``floor``: smallest upper threshold,
    N·m; ``hysteresis``: lower/upper ratio; the noise is measured on ``[t0 + skip, t0 + lead_in)``.
    """

    thresholds: Thresholds | None = None
    k_contact: float = 6.0
    k_collision: float = 12.0
    hysteresis: float = 0.5
    floor: float = 0.05
    lead_in: float = 0.5
    skip: float = 0.05

    def __post_init__(self) -> None:
        _check_hysteresis(self.hysteresis)
        if not (np.isfinite(self.k_contact) and 0 < self.k_contact <= self.k_collision < np.inf):
            raise ParameterError(f"detection: need 0 < k_contact <= k_collision, got {self.k_contact}, "
                                 f"{self.k_collision}")
        if not (np.isfinite(self.floor) and self.floor > 0):
            raise ParameterError(f"detection: floor must be > 0 N·m, got {self.floor}")
        if not (np.isfinite(self.lead_in) and np.isfinite(self.skip) and 0 <= self.skip < self.lead_in):
            raise ParameterError(f"detection: need 0 <= skip < lead_in (s), got skip={self.skip}, "
                                 f"lead_in={self.lead_in}")

    def describe(self) -> dict[str, object]:
        """JSON-ready settings."""
        out = {k: v for k, v in asdict(self).items() if k != "thresholds"}
        out["thresholds"] = "explicit" if self.thresholds is not None else "from noise on the lead-in"
        return out


def thresholds_from_noise(lead: np.ndarray, config: DetectorConfig) -> Thresholds:
    """Thresholds from lead-in estimates ``lead`` [m, n] (N·m): ``max(|median| + k·σ, floor)``."""
    lead = np.asarray(lead, dtype=float)
    if lead.ndim != 2 or lead.shape[0] < 2:
        raise SampleError(f"detection: the lead-in needs at least 2 samples to measure noise, got "
                          f"{lead.shape[0]}; lengthen it or give explicit thresholds")
    med = np.median(lead, axis=0)
    sigma = MAD_TO_STD * np.median(np.abs(lead - med), axis=0)
    base = np.abs(med)
    up_c = np.maximum(base + config.k_contact * sigma, config.floor)
    up_x = np.maximum(base + config.k_collision * sigma, config.floor)
    h = config.hysteresis
    return Thresholds(up_c, h * up_c, up_x, h * up_x, origin="noise")


@dataclass(frozen=True)
class Event:
    """One on-period of a level on a joint; times in s, ``peak`` the signed τ̂ of largest |τ̂| (N·m).

    ``end`` is the first sample back below the lower threshold (None while the event is still on).
    """

    joint: int
    joint_name: str
    level: str
    onset: float
    onset_index: int
    peak: float
    peak_time: float
    end: float | None = None
    end_index: int | None = None

    @property
    def duration(self) -> float | None:
        """end − onset, s (None while on)."""
        return None if self.end is None else self.end - self.onset

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (``dataclasses.asdict``'s, built directly: every field is a plain value)."""
        out = {name: getattr(self, name) for name in _EVENT_FIELDS}
        out["duration"] = self.duration
        return out


_EVENT_FIELDS = tuple(f.name for f in fields(Event))


def sort_key(event: Event) -> tuple[int, int, int]:
    """The canonical event order: onset sample, joint, level (contact before collision)."""
    return event.onset_index, event.joint, LEVELS.index(event.level)


@dataclass
class Detection:
    """Events of one estimate, the thresholds used and the time detection was armed (s)."""

    events: list[Event]
    thresholds: Thresholds | None
    armed_at: float | None
    warnings: list[str] = field(default_factory=list)


def hysteresis_state(x: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """On/off state of a comparator on x [N]: on after x > upper, off after x < lower, start off."""
    code = np.full(x.shape, -1, dtype=np.int8)
    code[x < lower] = 0
    code[x > upper] = 1
    idx = np.where(code >= 0, np.arange(x.size), -1)
    np.maximum.accumulate(idx, out=idx)
    return (idx >= 0) & (code[np.maximum(idx, 0)] == 1)


def hysteresis_episodes(x: np.ndarray, lower: float, upper: float) -> tuple[np.ndarray, np.ndarray]:
    """Onset and end indices of the on-periods of :func:`hysteresis_state` (end = len(x) if still on),
    without the [N] state: the comparator is off after every sample below ``lower``, so each on-period
    starts at the first sample above ``upper`` of a run of samples not below ``lower`` (NaN holds the
    state, as there) and lasts to that run's end. ``lower > upper`` takes the state path."""
    x = np.asarray(x)
    if not lower <= upper:
        return _episodes(hysteresis_state(x, lower, upper))
    low = x < lower
    if low.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    # runs of samples not below lower, [run_start, run_end): cut where ``low`` changes
    change = np.flatnonzero(low[1:] != low[:-1]) + 1
    into = ~low[change]  # a change into a run (else out of one)
    run_start, run_end = change[into], change[~into]
    if not low[0]:
        run_start = np.concatenate([[0], run_start])
    if not low[-1]:
        run_end = np.concatenate([run_end, [low.size]])
    high = x > upper
    # the first sample above upper in or after each run: the run's first sample when it is above, else a
    # rising edge of ``high`` (a sample above after one that is not): only the edges are listed, not every
    # sample above
    rises = np.flatnonzero(high[1:] > high[:-1]) + 1
    if run_start.size == 0 or (rises.size == 0 and not high[0]):
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    first_rise = np.searchsorted(rises, run_start, side="left")
    found = first_rise < rises.size
    onset = np.full(run_start.size, x.size, dtype=np.int64)
    onset[found] = rises[first_rise[found]]
    starts_high = high[run_start]
    onset[starts_high] = run_start[starts_high]
    on = onset < run_end
    return onset[on], run_end[on]


#: Mean segment length (samples) from which :func:`segment_argmax` takes one ``np.argmax`` per segment (a
#: Python call costs about what ~150 samples of the one-pass gather do).
LONG_SEGMENTS = 256


def segment_argmax(x: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Index of the first largest value of ``x`` [N] in each segment [starts[i], stops[i]) — what
    ``starts[i] + np.argmax(x[starts[i]:stops[i]])`` gives — for sorted, disjoint, non-empty segments, in
    one pass over the samples they cover (``x`` without NaN)."""
    starts = np.asarray(starts, dtype=np.int64)
    stops = np.asarray(stops, dtype=np.int64)
    if starts.size == 0:
        return np.zeros(0, dtype=np.int64)
    lengths = stops - starts
    if (lengths <= 0).any():
        raise ValueError("segment_argmax: empty segment")
    if int(lengths.sum()) >= LONG_SEGMENTS * starts.size:  # few long segments: one contiguous argmax each
        return np.array([a + int(x[a:b].argmax()) for a, b in zip(starts.tolist(), stops.tolist(), strict=True)],
                        dtype=np.int64)
    first = np.zeros(starts.size, dtype=np.int64)  # where each segment begins in the concatenation
    np.cumsum(lengths[:-1], out=first[1:])
    covered = np.repeat(starts - first, lengths)
    covered += np.arange(covered.size)  # the samples of every segment, one after the other
    values = x[covered]
    top = np.maximum.reduceat(values, first)
    at_top = np.flatnonzero(values == np.repeat(top, lengths))
    return covered[at_top[np.searchsorted(at_top, first)]]


def _episodes(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Onset and end indices of the on-periods of a boolean array (end = len(state) if still on)."""
    state = np.asarray(state, dtype=bool)
    if state.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    change = np.flatnonzero(state[1:] != state[:-1]) + 1  # where the state differs from the sample before
    up = state[change]
    onsets, ends = change[up], change[~up]
    if state[0]:
        onsets = np.concatenate([[0], onsets])
    if state[-1]:
        ends = np.concatenate([ends, [state.size]])
    return onsets.astype(np.int64, copy=False), ends.astype(np.int64, copy=False)


def _arm_index(t: np.ndarray, config: DetectorConfig) -> int:
    return int(np.searchsorted(t, t[0] + config.lead_in, side="left"))


def lead_span(t: np.ndarray, skip: float, lead_in: float) -> slice:
    """The samples of increasing times t [N] (s) with t[0] + skip <= t < t[0] + lead_in, as a slice (what
    that boolean mask keeps, found by bisection instead of a pass over every sample)."""
    if t.size == 0:
        return slice(0, 0)
    lo = int(np.searchsorted(t, t[0] + skip, side="left"))
    return slice(lo, max(lo, int(np.searchsorted(t, t[0] + lead_in, side="left"))))


def lead_in_disturbance(t: np.ndarray, reference: np.ndarray, config: DetectorConfig) -> float:
    """Largest |reference torque| (N·m) inside the lead-in the noise thresholds are measured on (0 when
    explicit thresholds are used): a lead-in that is not quiet makes those thresholds meaningless."""
    if config.thresholds is not None:
        return 0.0
    span = lead_span(np.asarray(t, dtype=float), config.skip, config.lead_in)
    lead = np.abs(np.asarray(reference, dtype=float)[span])
    return float(lead.max()) if lead.size else 0.0


def _check(t: np.ndarray, tau_ext: np.ndarray, joint_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    x = np.asarray(tau_ext, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if t.ndim != 1 or x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise SampleError(f"detection: need t [N] and tau_ext [N, n], got {t.shape} and {x.shape}")
    if x.shape[1] != len(joint_names):
        raise SampleError(f"detection: {len(joint_names)} joint names {list(joint_names)} "
                          f"for {x.shape[1]} joints")
    return t, x


def detect(t: np.ndarray, tau_ext: np.ndarray, joint_names: Sequence[str],
           config: DetectorConfig | None = None, blank: np.ndarray | None = None) -> Detection:
    """Events of τ̂_ext [N, n] (N·m) at times t [N] (s), in :func:`sort_key` order.

    ``blank`` [N] bool: samples where the observers re-settle after a reset (a gap, a restart): there
    every level is off (an event open at the reset ends there) and no noise is measured, as a detector
    started afresh after the re-settling time would see it."""
    config = config or DetectorConfig()
    names = tuple(joint_names)
    t, x = _check(t, tau_ext, names)
    quiet = np.ones(t.size, dtype=bool)
    if blank is not None and np.asarray(blank).any():
        quiet = ~np.asarray(blank, dtype=bool)
        x = np.where(quiet[:, None], x, 0.0)
    thr = config.thresholds
    warnings: list[str] = []
    arm = 0
    if thr is None:
        arm = _arm_index(t, config)
        span = lead_span(t, config.skip, config.lead_in)
        lead = x[span][quiet[span]]
        if arm >= t.size or lead.shape[0] < 2:
            warnings.append(f"detection off: the record ({t[-1] - t[0]:.3f} s) is shorter than the "
                            f"{config.lead_in} s lead-in needed to measure noise; "
                            "shorten the lead-in or give explicit thresholds")
            return Detection([], None, None, warnings)
        thr = thresholds_from_noise(lead, config)
    thr = thr.for_joints(len(names))
    events: list[Event] = []
    work = np.empty(t.size - arm)  # |τ̂| of one joint after another (one [N] array, not one per joint)
    for j, name in enumerate(names):
        raw = x[arm:, j]
        col = np.abs(raw, out=work)
        # the peak: largest |τ̂| (a NaN never is: it holds the comparator's state, an onset is above upper);
        # the largest |τ̂| is NaN exactly when one is (NumPy's max propagates NaN): no [N] mask to test
        peak_of = np.where(np.isnan(col), -np.inf, col) if np.isnan(col.max()) else col
        for level in LEVELS:
            lo, hi = thr.pair(level)
            onsets, ends = hysteresis_episodes(col, lo[j], hi[j])
            peaks = segment_argmax(peak_of, onsets, ends)
            # the events' times and peaks gathered at once (the same float64 values as Python floats)
            last = t.size - 1
            onset_t = t[onsets + arm].tolist()
            peak_v, peak_t = raw[peaks].tolist(), t[peaks + arm].tolist()
            end_t = t[np.minimum(ends + arm, last)].tolist()
            for k0, k1, t0_, pv, tp, t1_ in zip(onsets.tolist(), ends.tolist(), onset_t, peak_v, peak_t, end_t,
                                               strict=True):
                closed = k1 < col.size
                events.append(Event(j, name, level, t0_, arm + k0, pv, tp, t1_ if closed else None,
                                    arm + k1 if closed else None))
    events.sort(key=sort_key)
    return Detection(events, thr, float(t[arm]), warnings)


_F64 = np.dtype(np.float64)


class Detector:
    """Streaming twin of :func:`detect`: ``feed(t, τ̂)`` one sample at a time, same events.

    ``feed`` returns the events that changed at this sample: a new event (``end`` None, peak so far) at
    its onset and the finished event (``end`` set) when it ends. :meth:`events` lists every event so far
    (open ones with their peak so far) in the batch order; :meth:`finish` returns the still-open ones.
    """

    def __init__(self, joint_names: Sequence[str], config: DetectorConfig | None = None) -> None:
        self.joint_names = tuple(joint_names)
        self.config = config or DetectorConfig()
        given = self.config.thresholds
        self._given = None if given is None else given.for_joints(len(self.joint_names))
        self.reset()

    def reset(self) -> None:
        """Forget everything (thresholds from noise are measured again on the next lead-in)."""
        self.thresholds: Thresholds | None = self._given
        self.armed_at: float | None = None
        self._t0: float | None = None
        self._lead: list[np.ndarray] = []
        self._k = 0
        self._open: dict[tuple[int, str], Event] = {}
        self._closed: list[Event] = []
        self._floor: float | None = None  # the lowest onset threshold, N·m (once armed)
        #: (level, lower, upper thresholds as float lists) per level, of the thresholds in ``_pairs_of``
        self._pairs: list[tuple[str, list[float], list[float]]] = []
        self._pairs_of: Thresholds | None = None

    def _arm(self, t: float) -> None:
        if self.thresholds is None:
            if len(self._lead) < 2:
                raise SampleError(f"detection: the lead-in needs at least 2 samples to measure noise, got "
                                  f"{len(self._lead)}; lengthen it or give explicit thresholds")
            self.thresholds = thresholds_from_noise(np.array(self._lead), self.config)
            self._lead = []
        self.armed_at = t

    def feed(self, t: float, tau_ext: np.ndarray, blank: bool = False) -> list[Event]:
        """Take τ̂_ext [n] (N·m) at time t (s); return the events that started or ended here.

        ``blank``: the observers re-settle after a reset here (as :func:`detect`'s ``blank``): every level
        is off (an open event ends at this sample) and the sample measures no noise."""
        x = tau_ext if type(tau_ext) is np.ndarray and tau_ext.ndim == 1 and tau_ext.dtype == _F64 else \
            np.asarray(tau_ext, dtype=float).reshape(-1)
        if x.size != len(self.joint_names):
            raise SampleError(f"detection: sample {self._k} has {x.size} values for "
                              f"{len(self.joint_names)} joints")
        k = self._k
        self._k += 1
        t = float(t)
        if self.armed_at is None:
            if self._t0 is None:
                self._t0 = t
            if self.thresholds is None and t < self._t0 + self.config.lead_in:
                if t >= self._t0 + self.config.skip and not blank:
                    self._lead.append(x.copy())
                return []
            self._arm(t)
        if blank:
            x = np.zeros_like(x)
        thr = self.thresholds
        assert thr is not None
        if not self._open:  # nothing open: only an onset can change, and none comes below every threshold
            floor = self._floor
            if floor is None:
                floor = self._floor = float(min(thr.pair(level)[1].min() for level in LEVELS))
            if all(map(floor.__ge__, map(abs, x.tolist()))):  # every |v| <= floor (a NaN takes the full path)
                return []
        changed: list[Event] = []
        if self._pairs_of is not thr:  # the thresholds as floats, once (the same comparisons as on the arrays)
            self._pairs = [(level, *(a.tolist() for a in thr.pair(level))) for level in LEVELS]
            self._pairs_of = thr
        pairs, opened, names = self._pairs, self._open, self.joint_names
        for j, v in enumerate(x.tolist()):
            a = abs(v)
            for level, lo, hi in pairs:
                ev = opened.get((j, level))
                if ev is None:
                    if a > hi[j]:
                        ev = Event(j, names[j], level, t, k, v, t)
                        opened[(j, level)] = ev
                        changed.append(ev)
                elif a < lo[j]:
                    done = Event(j, names[j], level, ev.onset, ev.onset_index, ev.peak, ev.peak_time, t, k)
                    del opened[(j, level)]
                    self._closed.append(done)
                    changed.append(done)
                elif a > abs(ev.peak):
                    opened[(j, level)] = Event(j, names[j], level, ev.onset, ev.onset_index, v, t)
        return changed

    def events(self) -> list[Event]:
        """Every event so far (closed and open), in :func:`sort_key` order."""
        return sorted([*self._closed, *self._open.values()], key=sort_key)

    def finish(self) -> list[Event]:
        """The events still on at the end of the record (``end`` None), in :func:`sort_key` order."""
        return sorted(self._open.values(), key=sort_key)


# ------------------------------------------------------------------ scoring against a reference

@dataclass(frozen=True)
class Episode:
    """A period where the reference |τ_ext| on ``joint`` exceeds the onset level; times in s, peak N·m."""

    joint: int
    onset: float
    end: float | None
    peak: float
    onset_index: int
    end_index: int


def reference_episodes(t: np.ndarray, reference: np.ndarray, level: float = 0.1,
                       resets: Sequence[int] = ()) -> list[Episode]:
    """Where the reference τ_ext [N, n] crosses ``level`` N·m (in |·|); sorted by onset, then joint.

    ``resets``: sample indices where the observers and detectors start afresh (gaps, restarts): an episode
    on across one is scored as two, the second starting at the reset (a fresh detector must find it again)."""
    t = np.asarray(t, dtype=float)
    ref = np.asarray(reference, dtype=float)
    if not (np.isfinite(level) and level > 0):
        raise ParameterError(f"detection: the reference onset level must be > 0 N·m, got {level}")
    out: list[Episode] = []
    cuts = sorted({0, t.size, *(int(r) for r in resets if 0 < int(r) < t.size)})
    for j in range(ref.shape[1]):
        col = np.abs(ref[:, j])
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            onsets, ends = _episodes(col[a:b] > level)
            for k0, k1 in zip((onsets + a).tolist(), (ends + a).tolist(), strict=True):
                kp = k0 + int(col[k0:k1].argmax())
                out.append(Episode(j, float(t[k0]), float(t[k1]) if k1 < t.size else None, float(ref[kp, j]),
                                   k0, k1))
    out.sort(key=lambda e: (e.onset_index, e.joint))
    return out


def score_detection(events: Sequence[Event], episodes: Sequence[Episode], joint_names: Sequence[str],
                    grace: float = 0.2) -> dict[str, dict[str, dict[str, object]]]:
    """Per joint name and level: detected / missed episodes, delays (s), false alarms.

    An event detects an episode on the same joint when its onset lies in [onset, end + ``grace``] (s), or
    when it is already on at the episode's onset (delay 0); each event counts for one episode at most.
    Events that detect none are false alarms.
    """
    out: dict[str, dict[str, dict[str, object]]] = {}
    for j, name in enumerate(joint_names):
        eps = sorted((e for e in episodes if e.joint == j), key=lambda e: e.onset)
        out[name] = {}
        for level in LEVELS:
            evs = sorted((e for e in events if e.joint == j and e.level == level), key=lambda e: e.onset)
            delays = _match(evs, eps, grace)
            found = [d for d in delays if d is not None]
            out[name][level] = {
                "episodes": len(eps), "detected": len(found), "missed": len(eps) - len(found),
                "false_alarms": len(evs) - len(found), "delays": delays,
                "mean_delay": float(np.mean(found)) if found else None,
                "median_delay": float(np.median(found)) if found else None,
                "max_delay": float(np.max(found)) if found else None,
            }
    return out


def _on_at(ev: Event, t: float) -> bool:
    """Whether the event is still on at time t (s)."""
    return ev.end is None or ev.end > t


def _match(evs: Sequence[Event], eps: Sequence[Episode], grace: float) -> list[float | None]:
    """Delay (s) per episode of the event that detects it (None: missed); both sorted by onset.

    One pass: an event that starts before an episode and is over by its onset can detect no later
    episode either, so a single cursor walks the events.
    """
    delays: list[float | None] = []
    i = 0
    for ep in eps:
        stop = np.inf if ep.end is None else ep.end + grace
        while i < len(evs) and evs[i].onset < ep.onset and not _on_at(evs[i], ep.onset):
            i += 1  # over before this episode began: a false alarm
        hit: float | None = None
        if i < len(evs) and evs[i].onset <= stop:
            hit = round(max(0.0, evs[i].onset - ep.onset), 9)
            i += 1
        delays.append(hit)
    return delays
