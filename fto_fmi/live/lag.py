"""How far the listener is behind: latency histograms and the lag behind the bus.

:class:`LatencyStats`: durations in a fixed 1 µs histogram (bounded memory). :class:`LagMeter`: the lag
of the sample being estimated behind the bus — ``bus timestamp of the newest frame − t_sample`` (s), both on
the bus clock (the clock that stamps the frames; over the loopback bridge the sender's, which stamps each
frame with its sample's time).

The newest frame *on the bus* is not always the newest one the listener has read: a listener working off
a backlog (frames queued in the socket or the bridge) reads old frames. With the host clock given, the
meter estimates the bus clock now as ``host − offset``, where ``offset`` is host − newest frame timestamp
measured at the latest **fresh** sample: one whose frames the listener waited for (it had read every
frame queued before them, so the newest frame it had was the newest on the bus). Between fresh samples a
backlog shows as the host clock running ahead of the frames. The offset holds whatever separates the two
clocks at that moment — a sender that runs late but stamps its planned sample times, the transport — so
a late sender is not taken for a lagging listener. (The smallest host − timestamp seen over the whole run,
used before, was: once the sender fell behind its plan, every later sample counted its lateness as lag.)

Above ``limit`` (s, default :data:`MAX_LAG`) the listener is **lagging**: it warns, and the alarms it raises
then are marked unreliable (they come late); it is back once the lag falls below half the limit.
"""

from __future__ import annotations

import math

import numpy as np

#: Default limit (s) of the lag behind the bus above which alarms are unreliable.
MAX_LAG = 0.05


class LatencyStats:
    """Latencies in a histogram of ``resolution``-s bins (default 1 µs) up to ``limit`` s (larger ones
    counted as overflow)."""

    def __init__(self, limit: float = 0.1, resolution: float = 1e-6) -> None:
        self.resolution = float(resolution)
        self._per_s = 1.0 / self.resolution
        self._bins = np.zeros(int(round(limit * self._per_s)) + 1, dtype=np.int64)
        self._last = self._bins.size - 1
        self._pending: list[int] = []  # bin indices not yet counted into the histogram (one NumPy call per block)
        self.count = 0
        self.max = 0.0
        self.overflow = 0

    @property
    def bins(self) -> np.ndarray:
        """Counts per bin (the last bin also holds the overflow)."""
        if self._pending:
            np.add.at(self._bins, self._pending, 1)
            self._pending = []
        return self._bins

    def add(self, seconds: float) -> None:
        """Record one latency (s)."""
        self.count += 1
        if seconds > self.max:
            self.max = seconds
        i = int(round(seconds * self._per_s))
        if i < 0:
            i = 0
        elif i > self._last:
            self.overflow += 1
            i = self._last
        pending = self._pending
        pending.append(i)
        if len(pending) >= 512:
            _ = self.bins

    def quantile(self, p: float) -> float | None:
        """The p-quantile (0 … 1), s, to the resolution (None when empty)."""
        if self.count == 0:
            return None
        rank = max(1, int(np.ceil(p * self.count)))
        return float(np.searchsorted(np.cumsum(self.bins), rank)) * self.resolution

    def describe(self) -> dict[str, object]:
        """p50, p99 and max in ms, and the count."""
        def ms(x: float | None) -> float | None:
            return None if x is None else round(x * 1e3, 4)
        return {"count": self.count, "p50_ms": ms(self.quantile(0.5)), "p99_ms": ms(self.quantile(0.99)),
                "max_ms": ms(self.max if self.count else None), "over_limit": self.overflow}


class LagMeter:
    """The lag behind the bus (see the module docstring); feed every frame's timestamp (:meth:`frame`) and
    every estimated sample (:meth:`sample`)."""

    def __init__(self, limit: float = MAX_LAG) -> None:
        if not (math.isfinite(limit) and limit > 0):
            raise ValueError(f"lag limit must be > 0 s, got {limit}")
        self.limit = float(limit)
        self.stats = LatencyStats(limit=max(20.0, 20 * self.limit), resolution=1e-4)  # 0.1 ms bins
        self.newest = -math.inf       #: timestamp of the newest frame received, s (bus clock)
        self.offset: float | None = None  #: host − newest frame timestamp at the latest fresh sample, s
        self.current: float | None = None  #: lag of the latest sample, s
        self.lagging = False
        self.over = 0                 #: samples estimated while lagging
        self.episodes = 0             #: times the lag went above the limit

    def frame(self, stamp: float) -> None:
        """A frame with bus timestamp ``stamp`` (s) was received."""
        if stamp > self.newest:
            self.newest = stamp

    def sample(self, t: float, host: float | None = None, fresh: bool = False) -> str | None:
        """The sample of bus time ``t`` (s) is being estimated, at host time ``host`` (s; None: judge by the
        frames alone); ``fresh``: the listener waited for this sample's frames (see the module docstring;
        the first sample with a host time counts as fresh). Returns ``"over"`` when the lag just went above
        the limit, ``"back"`` when it just fell below half of it, else None."""
        now = self.newest
        if host is not None and now > -math.inf:
            if fresh or self.offset is None:
                self.offset = host - now
            now = max(now, host - self.offset)
        lag = now - t if now > -math.inf else 0.0
        self.current = lag
        self.stats.add(max(0.0, lag))
        change = None
        if not self.lagging and lag > self.limit:
            self.lagging = True
            self.episodes += 1
            change = "over"
        elif self.lagging and lag < 0.5 * self.limit:
            self.lagging = False
            change = "back"
        if self.lagging:
            self.over += 1
        return change

    def describe(self) -> dict[str, object]:
        """p50 / p99 / max (ms), the limit, samples over it and episodes, for the summary."""
        return {**self.stats.describe(), "limit_ms": round(self.limit * 1e3, 4),
                "clock_offset_ms": None if self.offset is None else round(self.offset * 1e3, 4),
                "current_ms": None if self.current is None else round(self.current * 1e3, 4),
                "lagging_samples": self.over, "episodes": self.episodes, "lagging": self.lagging}
