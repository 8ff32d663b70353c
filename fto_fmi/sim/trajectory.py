"""Quintic point-to-point reference: zero velocity and acceleration at both ends, then hold."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError


@dataclass(frozen=True)
class Quintic:
    """From ``q_start`` to ``q_end`` (rad) over ``duration`` s starting at ``t0`` s, then held."""

    q_start: tuple[float, ...]
    q_end: tuple[float, ...]
    duration: float
    t0: float = 0.0

    def __post_init__(self) -> None:
        if len(self.q_start) != len(self.q_end):
            raise ParameterError(f"quintic: q_start has {len(self.q_start)} joints, q_end {len(self.q_end)}")
        if not self.duration > 0:
            raise ParameterError(f"quintic: duration must be > 0 s, got {self.duration}")

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference (q rad, q̇ rad/s, q̈ rad/s²) at t, each [..., n]."""
        s = np.clip((np.asarray(t, dtype=float) - self.t0) / self.duration, 0.0, 1.0)[..., None]
        dq = np.asarray(self.q_end) - np.asarray(self.q_start)
        T = self.duration
        pos = 10 * s**3 - 15 * s**4 + 6 * s**5
        vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        acc = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return np.asarray(self.q_start) + dq * pos, dq * vel, dq * acc
