"""Which clock a ROS 2 record's samples use: ``header.stamp`` or the log (receive) time, checked against
each other.

A JointState carries two times: the publisher's ``header.stamp`` and the recorder's log time. Stamps are
the better clock (no transport jitter) when they are usable; they are not when a ``use_sim_time`` node
publishes before ``/clock`` arrives (stamps 0), when a node restarts its clock (a backwards step), or when
they are all 0. The rules (``clock`` = ``"auto"``, the default, or ``"stamp"`` / ``"log"`` to choose):

- ``log``: the log time, whatever the stamps say.
- ``stamp`` and ``auto``: a **prefix** of messages whose stamps are 0 (more than one, or one followed by
  a jump of more than 10 typical steps: a single 0 then the usual step is a record starting at t = 0) or
  lie before a later backwards step (at most :data:`PREFIX_LIMIT` of the record) is dropped and counted
  (``stamp_prefix_dropped``);
- ``auto`` only: stamps that are all 0, or that still go backwards after the prefix, are unusable: the log
  time is used instead (counted ``log_time_used``) when it increases; with ``stamp`` the reader then
  reports the backwards step as an error.

Times are int64 ns; the function returns the indices of the messages kept and their times.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..errors import ParameterError
from .report import ReadReport

Clock = Literal["auto", "stamp", "log"]
CLOCKS: tuple[str, ...] = ("auto", "stamp", "log")

#: Largest share of a record that may be dropped as a bad-stamp prefix (beyond it the stamps are unusable).
PREFIX_LIMIT = 0.1


def check_clock(clock: str) -> Clock:
    """``clock`` if it is one of :data:`CLOCKS`, else a ParameterError."""
    if clock not in CLOCKS:
        raise ParameterError(f"--clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
    return clock  # type: ignore[return-value]


def _bad_prefix(stamps: np.ndarray) -> int:
    """Messages at the start whose stamps are 0 or precede a backwards step inside the first
    :data:`PREFIX_LIMIT` of the record (0: none)."""
    n = stamps.size
    limit = max(int(PREFIX_LIMIT * n), 1)
    head = stamps[: limit + 1]
    cut = 0
    zero = np.flatnonzero(head <= 0)
    if zero.size:
        k = int(zero[-1]) + 1
        steps = np.diff(stamps)
        typical = float(np.median(steps[steps > 0])) if (steps > 0).any() else 0.0
        # one stamp 0 followed by the usual step is a record that starts at t = 0, not a clock not set
        if k > 1 or (k < n and typical > 0 and stamps[k] - stamps[k - 1] > 10 * typical):
            cut = k
    back = np.flatnonzero(np.diff(head) < 0)
    if back.size:
        cut = max(cut, int(back[-1]) + 1)
    return cut if cut <= limit else 0


def _goes_back(ns: np.ndarray) -> bool:
    """Whether some time of ``ns`` [N] (int64) is below the one before it (a comparison of neighbours: no
    [N - 1] array of differences)."""
    return bool((ns[1:] < ns[:-1]).any())


def choose_clock(stamps: np.ndarray, log_times: np.ndarray, clock: Clock, report: ReadReport,
                 topic: str) -> tuple[int, np.ndarray]:
    """(first message kept, the times in ns of the messages from it on) by the rules above: the messages
    kept are always those from one index on (no array of their indices)."""
    stamps = np.asarray(stamps, dtype=np.int64)
    log_times = np.asarray(log_times, dtype=np.int64)
    if clock == "log":
        return 0, log_times
    if stamps.size > 1 and not stamps.any():
        if clock == "auto":
            report.count(f"log_time_used:{topic}", 1,
                         f"{topic}: every header.stamp is zero; used the log time instead (--clock log)")
            return 0, log_times
        return 0, stamps
    cut = _bad_prefix(stamps)
    if cut:
        report.count("stamp_prefix_dropped", cut,
                     f"{topic}: the first {cut} message(s) have a zero or later-reset header.stamp (a node "
                     "publishing before its clock); dropped them (--clock log keeps them on the log time)")
    times = stamps[cut:]
    if clock == "auto" and times.size > 1 and _goes_back(times) and not _goes_back(log_times[cut:]):
        k = int(np.argmax(times[1:] < times[:-1])) + 1 + cut
        report.count(f"log_time_used:{topic}", 1,
                     f"{topic}: header.stamp goes backwards at message {k}; used the log time instead "
                     "(--clock stamp refuses such a record)")
        return cut, log_times[cut:]
    return cut, times


def choose_times(stamps: np.ndarray, log_times: np.ndarray, clock: Clock, report: ReadReport,
                 topic: str) -> tuple[np.ndarray, np.ndarray]:
    """(indices of the messages kept, their times in ns) by the rules above (:func:`choose_clock`)."""
    cut, times = choose_clock(stamps, log_times, clock, report, topic)
    return np.arange(cut, np.asarray(stamps).size), times
