"""Gaps in a record, for every format: where samples are missing, the observers start afresh.

The observers integrate over each actual sample interval with the inputs held (explicit Euler). Across a
gap — a recorder that paused, a dropped connection, a robot stopped and restarted — that holds one sample's
inputs over a long interval: the estimate jumps by the integral of a stale input and then rings (a 1 s pause
of a 1 kHz record gives FTO RMSE 5.75 N·m instead of 0.30). So an interval longer than ``max_gap`` marks a
**reset** at the sample after it (``meta["resets"]``, as the CAN reader marks its restarts and gaps):
:func:`fto_fmi.pipeline.estimate` re-initialises every observer there, detection restarts after the
re-settling time, and the scores leave that re-settling span out (see :data:`fto_fmi.pipeline.RESETTLE`).

Default ``max_gap``: :data:`GAP_PERIODS` median sample periods (5 ms at 1 kHz). Fewer periods would reset
at the ordinary jitter and single lost messages of a ROS 2 or CAN log (intervals of 2–3 periods are
common); the explicit Euler step of the paper's FTO/ESO gains (K₁ = 200, K₂ = 10⁴: a double pole at
100 rad/s) stays stable up to 20 ms (20 periods at 1 kHz) but its error grows with the held interval, and
4 lost samples in a row are where a recorder has stopped keeping up rather than jittered. ``max_gap`` (s,
CLI ``--max-gap``) sets it explicitly.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..samples import RESETS_KEY, JointSamples
from .report import ReadReport

#: Default gap threshold in median sample periods.
GAP_PERIODS = 5.0
#: Gaps named in the warning (all are counted and kept as resets).
NAMED = 5


def check_max_gap(max_gap: float | None) -> float | None:
    """``max_gap`` (s) if None or finite and > 0, else a ParameterError."""
    if max_gap is None:
        return None
    if not (isinstance(max_gap, (int, float)) and math.isfinite(max_gap) and max_gap > 0):
        raise ParameterError(f"--max-gap must be a finite time > 0 s, got {max_gap!r}")
    return float(max_gap)


def gap_threshold(t: np.ndarray, max_gap: float | None = None) -> float | None:
    """The gap threshold (s) for times ``t`` (s): ``max_gap`` or :data:`GAP_PERIODS` median periods."""
    max_gap = check_max_gap(max_gap)
    if max_gap is not None:
        return max_gap
    dt = np.diff(t)
    if dt.size == 0:
        return None
    return GAP_PERIODS * float(np.median(dt))


def mark_gaps(samples: JointSamples, max_gap: float | None = None) -> JointSamples:
    """The samples with a reset after every interval longer than the threshold (counted ``gaps`` in the
    read report, the longest named in its warning); resets the source already marked are kept, not
    counted twice."""
    max_gap = check_max_gap(max_gap)
    dt = np.diff(samples.t)
    if dt.size == 0:
        return samples
    median: float | None = None
    if max_gap is None:  # gap_threshold's default, on the intervals at hand
        median = float(np.median(dt))
        limit = GAP_PERIODS * median
    else:
        limit = max_gap
    idx = np.flatnonzero(dt > limit) + 1
    if idx.size == 0:
        return samples
    existing = set(samples.reset_indices().tolist())
    new = [int(i) for i in idx if int(i) not in existing]
    if not new:
        return samples
    report = samples.meta.get("read_report")
    if not isinstance(report, ReadReport):
        report = ReadReport(samples.source)
    period = float(np.median(dt)) if median is None else median
    named = sorted(new, key=lambda i: -dt[i - 1])[:NAMED]
    listing = ", ".join(f"{dt[i - 1]:.3f} s at t={samples.t[i]:.3f} s (sample {i})" for i in sorted(named))
    more = f" and {len(new) - len(named)} more" if len(new) > len(named) else ""
    report.count("gaps", len(new),
                 f"{len(new)} gap(s) longer than {limit * 1e3:.3g} ms ({limit / period:.3g} sample periods; "
                 f"--max-gap): {listing}{more}; the observers and detectors start afresh after each")
    resets = list(samples.meta.get(RESETS_KEY) or [])  # type: ignore[call-overload]
    resets += [(float(samples.t[i]), "gap") for i in new]
    resets.sort(key=lambda r: r[0])
    return samples.with_meta(dict(samples.meta) | {RESETS_KEY: resets, "read_report": report})


__all__ = ["GAP_PERIODS", "check_max_gap", "gap_threshold", "mark_gaps"]
