"""External-torque profiles τ_d(t, q, q̇) in N·m, one joint each, summed by :class:`Disturbances`.

Every profile is a frozen dataclass, so a scenario's disturbances print and serialise as plain data.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError


@dataclass(frozen=True)
class Step:
    """``amplitude`` N·m on ``joint`` for start <= t < end (s)."""

    joint: int
    amplitude: float
    start: float
    end: float = np.inf

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.where((t >= self.start) & (t < self.end), self.amplitude, 0.0)


@dataclass(frozen=True)
class Ramp:
    """Linear rise 0 → ``amplitude`` N·m over [start, end] s, then held (or back to 0 if ``drop``)."""

    joint: int
    amplitude: float
    start: float
    end: float
    drop: bool = False

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        ramp = self.amplitude * np.clip((t - self.start) / (self.end - self.start), 0.0, 1.0)
        return np.where(t >= self.end, 0.0, ramp) if self.drop else ramp


@dataclass(frozen=True)
class Sine:
    """``amplitude`` sin(2π f (t − start)) N·m on ``joint`` for start <= t < end."""

    joint: int
    amplitude: float
    frequency: float
    start: float = 0.0
    end: float = np.inf

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        on = (t >= self.start) & (t < self.end)
        return np.where(on, self.amplitude * np.sin(2 * np.pi * self.frequency * (t - self.start)), 0.0)


@dataclass(frozen=True)
class CollisionImpulse:
    """A collision: half-sine pulse of ``peak`` N·m lasting ``width`` s from ``onset`` s."""

    joint: int
    peak: float
    onset: float
    width: float = 0.05

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        phase = (t - self.onset) / self.width
        return np.where((phase >= 0) & (phase < 1), self.peak * np.sin(np.pi * np.clip(phase, 0, 1)), 0.0)


@dataclass(frozen=True)
class PayloadChange:
    """A payload picked up at ``start`` s: the static load ``−G_extra(q)`` it adds on every joint.

    ``gravity_delta`` maps q [..., n] to the extra gravity torque (N·m) of the payload; the profile
    acts on all joints (``joint`` = -1). The payload's inertia is not modelled (quasi-static).
    """

    gravity_delta: object
    start: float
    joint: int = -1

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        load = -np.asarray(self.gravity_delta(q))  # type: ignore[operator]
        return np.where((np.asarray(t) >= self.start)[..., None], load, 0.0)


Profile = Step | Ramp | Sine | CollisionImpulse | PayloadChange


class Disturbances:
    """The sum of profiles on an n-joint arm: ``τ_d(t, q, q̇)`` → [..., n] N·m."""

    def __init__(self, n: int, profiles: Sequence[Profile] = ()) -> None:
        self.n = n
        self.profiles = tuple(profiles)
        for prof in self.profiles:
            if prof.joint != -1 and not 0 <= prof.joint < n:
                raise ParameterError(f"disturbance {prof} acts on joint {prof.joint}, arm has {n} joints")

    def __call__(self, t: float | np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        t_arr = np.asarray(t, dtype=float)
        out = np.zeros(np.broadcast_shapes(t_arr.shape + (self.n,), np.shape(q)))
        for prof in self.profiles:
            if prof.joint == -1:
                out += prof.value(t_arr, q, qd)
            else:
                out[..., prof.joint] += prof.value(t_arr, q, qd)
        return out

    def describe(self) -> list[dict[str, object]]:
        """The profiles as JSON-ready dicts."""
        out = []
        for prof in self.profiles:
            d: dict[str, object] = {"kind": type(prof).__name__}
            for key, value in asdict(prof).items():
                if callable(value):
                    value = repr(value)
                elif isinstance(value, float) and not np.isfinite(value):
                    value = None  # open-ended window
                d[key] = value
            out.append(d)
        return out
