"""Plausibility of a joint-state record, and of the robot model used on it.

A log can be read without error and still be wrong in ways that give confident, wrong estimates. These
checks name such logs: a counted warning (ReadReport key) where an estimate can still be computed, a
:class:`~fto_fmi.errors.SampleError` where nothing sensible can be.

Record checks (:func:`record_findings`; applied to every format by :func:`check_record` after reading, and
on windows of a live stream by :class:`StreamMonitor`):

===================================  ========================  ============================================
what                                 key                       outcome
===================================  ========================  ============================================
velocity frozen (constant, e.g. all  ``velocity_frozen``       warning; the velocity is derived from
0) while the joint's position moves                            position instead (as for a log without one)
effort frozen on a joint while the   ``effort_frozen``         warning (error when every joint's effort is
arm moves                                                      frozen: the log carries no torque)
position frozen while the joint's    ``position_frozen``       warning
recorded velocity says it moves
position beyond one turn either way  ``position_out_of_range`` warning: degrees in a [rad] column?
(|q| > :data:`POSITION_RANGE` rad)
median sample interval outside       ``implausible_interval``  error above :data:`MAX_INTERVAL` s (ms or µs
[:data:`MIN_INTERVAL`,                                         written as s); warning below
:data:`MAX_INTERVAL`] s                                        :data:`MIN_INTERVAL` s
===================================  ========================  ============================================

"Moves" means the position spans more than :data:`MOVING` rad over the record (or window).

Model check (:func:`model_fit`, after estimating): on the quiet lead-in ``[t0 + skip, t0 + lead_in)`` the
residual ``r = τ̂_ext − τ_ext,ref`` (``τ̂_ext`` alone without a reference) of a model that fits the log has
a median near 0 N·m; a median (bias) above ``max(BIAS_SIGMAS · σ, BIAS_FLOOR)``, with σ the residual's
robust noise (1.4826 · MAD), means the robot model does not fit the log ("bias X N·m on J"): the
thresholds and delays derived from that lead-in mean nothing.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import SampleError
from .samples import JointSamples

if TYPE_CHECKING:
    from .logs.report import ReadReport

#: A joint "moves" when its position spans more than this (rad) over the record or window.
MOVING = 1e-3
#: |position| above this (rad, one turn either way, +1 %) is beyond any arm joint's range in radians.
POSITION_RANGE = 2 * math.pi * 1.01
#: Median sample intervals (s) a robot joint-state log can have: 1 MHz .. 2 Hz.
MIN_INTERVAL, MAX_INTERVAL = 1e-6, 0.5
#: A lead-in residual median above max(BIAS_SIGMAS · its robust σ, BIAS_FLOOR N·m) is a model bias.
BIAS_SIGMAS, BIAS_FLOOR = 8.0, 0.2
#: Fewest lead-in samples the model check needs.
MIN_LEAD_SAMPLES = 20
#: Robust standard deviation from the median absolute deviation (Gaussian consistency factor).
MAD_TO_STD = 1.4826


@dataclass(frozen=True)
class Finding:
    """One implausibility: ``key`` (ReadReport counter), ``joint`` index (None: the whole record),
    ``fatal`` (nothing sensible can be computed) and a one-line ``message``."""

    key: str
    message: str
    joint: int | None = None
    fatal: bool = False


def _frozen(x: np.ndarray) -> np.ndarray:
    """Per column of x [N, n]: every value equal to the first (a stuck or unrecorded signal)."""
    return np.all(x == x[:1], axis=0) if x.shape[0] > 1 else np.zeros(x.shape[1], dtype=bool)


def _column_range(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of x [N, n] (N >= 1): (min, max), one strided pass per column and bound."""
    cols = range(x.shape[1])
    return (np.array([np.min(x[:, j]) for j in cols], dtype=np.float64),
            np.array([np.max(x[:, j]) for j in cols], dtype=np.float64))


def _frozen_of(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """:func:`_frozen` from the columns' range: a column of finite values is all equal to its first value
    exactly when its min equals its max (0.0 and -0.0 compare equal both ways); a column holding NaN/Inf
    is compared value by value."""
    if x.shape[0] <= 1:
        return np.zeros(x.shape[1], dtype=bool)
    finite = np.isfinite(lo) & np.isfinite(hi)
    out = lo == hi
    if not finite.all():
        out[~finite] = _frozen(x[:, ~finite])
    return out


def _value(x: float) -> str:
    return "0" if x == 0 else f"{x:.4g}"


def findings_from_aggregates(*, n_rows: int, median_dt: float | None, span: np.ndarray, travel: np.ndarray,
                             frozen: tuple[np.ndarray, ...], first: tuple[np.ndarray, ...], peak: np.ndarray,
                             names: Sequence[str], velocity_recorded: bool) -> list[Finding]:
    """The implausibilities of a record from its aggregates (what :func:`record_findings` computes of a
    whole record; the analysis in chunks gathers them as the chunks pass): ``n_rows`` samples, the
    ``median_dt`` sample interval (s; None: no interval), ``span`` of q and ``peak`` of |q| per joint (rad),
    ``travel`` Σ|q̇|·Δt (rad), ``frozen`` (q, q̇, τ columns equal to their ``first`` row)."""
    out: list[Finding] = []
    if n_rows < 2 or median_dt is None:
        return out
    step = median_dt
    if step > MAX_INTERVAL:
        out.append(Finding("implausible_interval", fatal=True, message=(
            f"median sample interval {step:.6g} s ({1 / step:.3g} Hz) is implausible for a robot joint-state "
            f"log (expected {MIN_INTERVAL:g} .. {MAX_INTERVAL:g} s): are the times in ms or µs written as s? "
            "give t in seconds")))
    elif step < MIN_INTERVAL:
        out.append(Finding("implausible_interval", message=(
            f"median sample interval {step:.3g} s ({1 / step:.3g} Hz) is implausibly short for a robot "
            "joint-state log: are the times in another unit than s?")))
    moving = span > MOVING
    arm_moves = bool(moving.any())
    frozen_q, frozen_qd, frozen_tau = frozen
    q0, qd0, tau0 = first
    for j, name in enumerate(names):
        if velocity_recorded and frozen_qd[j] and moving[j]:
            out.append(Finding("velocity_frozen", joint=j, message=(
                f"velocity of {name} is frozen at {_value(float(qd0[j]))} rad/s over all {n_rows} samples "
                f"while its position moves by {span[j]:.3g} rad: not recorded?")))
        if frozen_q[j] and velocity_recorded and travel[j] > 10 * MOVING:
            out.append(Finding("position_frozen", joint=j, message=(
                f"position of {name} is frozen at {_value(float(q0[j]))} rad over all {n_rows} samples "
                f"while its velocity says it moves {travel[j]:.3g} rad: a stuck or unrecorded signal; its "
                "estimate is not meaningful")))
        if float(peak[j]) > POSITION_RANGE:
            out.append(Finding("position_out_of_range", joint=j, message=(
                f"position of {name} reaches {float(peak[j]):.4g} rad ({math.degrees(float(peak[j])):.4g}°), "
                "beyond any arm joint's range in rad: a position in degrees declared as rad? declare the unit "
                "([deg] column, joint map scale)")))
    if arm_moves and frozen_tau.any():
        if frozen_tau.all():
            out.append(Finding("effort_frozen", fatal=True, message=(
                f"effort is frozen on every joint ({', '.join(_value(float(v)) for v in tau0)} N·m over all "
                f"{n_rows} samples) while the arm moves: the log carries no joint torque (not recorded, or the "
                "wrong field or signal); nothing to estimate")))
        else:
            for j in np.flatnonzero(frozen_tau).tolist():
                out.append(Finding("effort_frozen", joint=j, message=(
                    f"effort of {names[j]} is frozen at {_value(float(tau0[j]))} N·m over all {n_rows} "
                    "samples while the arm moves: not recorded? its estimate is not meaningful")))
    return out


def record_findings(t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                    names: Sequence[str], *, velocity_recorded: bool = True) -> list[Finding]:
    """The implausibilities of a record: t [N] s, q [N, n] rad, qd [N, n] rad/s, tau [N, n] N·m."""
    n_rows = int(np.asarray(t).shape[0])
    if n_rows < 2:
        return []
    dt = np.diff(t)
    q_lo, q_hi = _column_range(q)
    with np.errstate(over="ignore", invalid="ignore"):
        span = q_hi - q_lo  # np.ptp
    frozen_q = _frozen_of(q, q_lo, q_hi)
    travel = np.zeros(len(names))
    if velocity_recorded and frozen_q.any():
        with np.errstate(over="ignore", invalid="ignore"):
            travel = np.sum(np.abs(qd[1:]) * dt[:, None], axis=0)  # rad the recorded velocity says it moved
    with np.errstate(invalid="ignore"):
        peak = np.maximum(np.abs(q_lo), np.abs(q_hi))  # max |q| per joint
    for j in np.flatnonzero(~np.isfinite(peak)).tolist():
        peak[j] = float(np.max(np.abs(q[:, j])))
    return findings_from_aggregates(
        n_rows=n_rows, median_dt=float(np.median(dt)), span=span, travel=travel,
        frozen=(frozen_q, _frozen_of(qd, *_column_range(qd)), _frozen_of(tau, *_column_range(tau))),
        first=(q[0], qd[0], tau[0]), peak=peak, names=names, velocity_recorded=velocity_recorded)


def check_record(samples: JointSamples, report: ReadReport | None = None) -> JointSamples:
    """The record after its plausibility checks: each finding counted in ``report`` (default: the
    samples' ``meta["read_report"]``) with its warning; a frozen velocity replaced by the derived one; a
    fatal finding raised as :class:`SampleError` naming the source."""
    from .logs.report import ReadReport  # on use: the live listener imports this module, not the readers
    from .logs.velocity import FILTER_DESCRIPTION, backward_difference

    rep = report if report is not None else samples.meta.get("read_report")
    if isinstance(rep, ReadReport):
        if report is None:  # a copy: the samples given keep their report as the reader made it
            rep = ReadReport(rep.source, Counter(rep.counters), list(rep.warnings), dict(rep.info))
    else:
        rep = ReadReport(samples.source)
    derived = rep["velocity_derived"] > 0
    found = record_findings(samples.t, samples.q, samples.qd, samples.tau, samples.joint_names,
                            velocity_recorded=not derived)
    for f in found:
        if f.fatal:
            raise SampleError(f"{samples.source}: {f.message}")
    counts: dict[str, int] = {}
    for f in found:
        counts[f.key] = counts.get(f.key, 0) + 1
    for f in found:
        if f.key not in rep.counters:
            rep.count(f.key, counts[f.key])
        rep.warn(f.message + ("; derived it from position instead" if f.key == "velocity_frozen" else ""))
    frozen = [f.joint for f in found if f.key == "velocity_frozen" and f.joint is not None]
    meta = dict(samples.meta) | {"read_report": rep}
    if not frozen:
        return samples.with_meta(meta)
    qd = samples.qd.copy()
    qd[:, frozen] = backward_difference(samples.t, samples.q[:, frozen])
    rep.info["velocity_replaced"] = [samples.joint_names[j] for j in frozen]
    rep.info.setdefault("velocity_filter", FILTER_DESCRIPTION)
    return replace(samples, qd=qd, meta=meta)


class StreamMonitor:
    """The record checks on a live stream: ``feed`` one sample at a time; every ``window`` samples the
    window is checked and the findings not reported before are returned (each key and joint once;
    counted every window in :attr:`counters`)."""

    def __init__(self, joint_names: Sequence[str], window: int = 1000, source: str = "<live>") -> None:
        if window < 2:
            raise SampleError(f"plausibility: the window needs at least 2 samples, got {window}")
        self.joint_names = tuple(joint_names)
        self.window = int(window)
        self.source = source
        self.counters: Counter[str] = Counter()
        n = len(self.joint_names)
        self._buf = np.empty((self.window, 1 + 3 * n))  # t, q, qd, tau per row
        self._rows = self._buf[:, 1:].reshape(self.window, 3, n)  # (a view) q, qd, tau of each row as [3, n]
        self._k = 0
        self._seen: set[tuple[str, int | None]] = set()

    def feed(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             state: np.ndarray | None = None) -> list[Finding]:
        """Take one sample (t s, q rad, qd rad/s, tau N·m of every joint); the new findings, if a window
        just completed. ``state``: the same q, qd, tau as the rows of one [3, n] array, when the caller has it
        (one copy instead of three)."""
        n = len(self.joint_names)
        k = self._k
        if state is not None:
            self._buf[k, 0] = t
            self._rows[k] = state
        else:
            row = self._buf[k]
            row[0] = t
            row[1:1 + n] = q
            row[1 + n:1 + 2 * n] = qd
            row[1 + 2 * n:] = tau
        self._k = k + 1
        if self._k < self.window:
            return []
        self._k = 0
        block = self._buf
        found = record_findings(block[:, 0], block[:, 1:1 + n], block[:, 1 + n:1 + 2 * n],
                                block[:, 1 + 2 * n:], self.joint_names)
        new = []
        for f in found:
            self.counters[f.key] += 1
            if (f.key, f.joint) not in self._seen:
                self._seen.add((f.key, f.joint))
                new.append(f)
        return new


# ------------------------------------------------------------------ the robot model

@dataclass(frozen=True)
class ModelFit:
    """The model check on the lead-in: per joint name the residual's median (bias) and robust σ (N·m)."""

    observer: str
    window: tuple[float, float]
    bias: dict[str, float]
    noise: dict[str, float]
    misfit: tuple[str, ...]
    reference: bool

    @property
    def warnings(self) -> list[str]:
        """One line when the model does not fit (else none)."""
        if not self.misfit:
            return []
        parts = ", ".join(f"{self.bias[j]:.3g} N·m on {j}" for j in self.misfit)
        quiet = "" if self.reference else " (or the lead-in is not quiet)"
        return [f"the robot model does not fit this log: bias {parts} over the lead-in "
                f"{self.window[0]:.3g} .. {self.window[1]:.3g} s ({self.observer}, noise "
                f"{max(self.noise[j] for j in self.misfit):.2g} N·m){quiet}; thresholds, delays and errors "
                "are not meaningful: give the robot's model (--robot, --urdf)"]

    def describe(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"observer": self.observer, "window": list(self.window), "reference": self.reference,
                "bias": self.bias, "noise": self.noise, "fits": not self.misfit, "misfit": list(self.misfit),
                "warnings": self.warnings}


def model_fit(t: np.ndarray, estimates: Mapping[str, np.ndarray], reference: np.ndarray | None,
              names: Sequence[str], lead_in: float, skip: float) -> ModelFit | None:
    """The model check of the first observer's τ̂_ext [N, n] (N·m) on ``[t0 + skip, t0 + lead_in)`` s;
    None when there is no observer or the lead-in has fewer than :data:`MIN_LEAD_SAMPLES` samples."""
    if not estimates:
        return None
    observer, est = next(iter(estimates.items()))
    t = np.asarray(t, dtype=np.float64)
    mask = (t >= t[0] + skip) & (t < t[0] + lead_in)
    if int(mask.sum()) < MIN_LEAD_SAMPLES:
        return None
    r = np.asarray(est, dtype=np.float64)[mask]
    if reference is not None:
        r = r - np.asarray(reference, dtype=np.float64)[mask]
    with np.errstate(invalid="ignore", over="ignore"):
        med = np.median(r, axis=0)
        sigma = MAD_TO_STD * np.median(np.abs(r - med), axis=0)
    limit = np.maximum(BIAS_SIGMAS * sigma, BIAS_FLOOR)
    bad = ~(np.abs(med) <= limit)  # NaN counts as a misfit
    return ModelFit(observer, (float(t[mask][0]), float(t[mask][-1])),
                    {nm: float(med[j]) for j, nm in enumerate(names)},
                    {nm: float(sigma[j]) for j, nm in enumerate(names)},
                    tuple(nm for j, nm in enumerate(names) if bad[j]), reference is not None)


def robot_label(robot: object, preset: str | None, urdf: str | None, from_log: bool) -> str:
    """How the robot model was chosen, for the console and ``summary.json``: preset, URDF file, the log's
    ``/robot_description`` or the default preset."""
    cls = type(robot).__name__
    joints = ", ".join(str(j) for j in getattr(robot, "joint_names", ()))
    if urdf is not None:
        how = f"URDF {urdf}"
    elif preset is not None:
        how = f"preset {preset.strip().lower()}"
    elif from_log:
        how = "URDF from the log's /robot_description"
    else:
        from .robots.select import DEFAULT_ROBOT

        how = f"preset {DEFAULT_ROBOT} (the default; name the robot with --robot or --urdf)"
    return f"{how}: {cls}, joints {joints}"
