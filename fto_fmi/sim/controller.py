"""Joint-space PID tracking controller running at the sample rate (optionally with gravity compensation)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..robots.base import RobotModel


@dataclass
class PID:
    """``τ = Kp e + Kd ė + Ki ∫e dt (+ G(q))`` per joint; gains in N·m/rad, N·m·s/rad, N·m/(rad·s)."""

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    gravity_compensation: bool = False
    _integral: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.kp, self.kd, self.ki = (np.asarray(g, dtype=float) for g in (self.kp, self.kd, self.ki))
        self.reset()

    @classmethod
    def from_bandwidth(cls, robot: RobotModel, q_ref: np.ndarray, w: float,
                       gravity_compensation: bool = False) -> PID:
        """Gains placing a triple-ish pole near ``w`` rad/s on each joint's diagonal inertia M_ii(q_ref):
        Kp = w² M_ii, Kd = 2w M_ii, Ki = w³/10 M_ii."""
        m = np.diag(robot.mass_matrix(np.asarray(q_ref, dtype=float)))
        return cls(w**2 * m, 2 * w * m, w**3 / 10 * m, gravity_compensation)

    def reset(self) -> None:
        """Zero the integral."""
        self._integral = np.zeros_like(self.kp)

    def __call__(self, q_ref: np.ndarray, qd_ref: np.ndarray, q: np.ndarray, qd: np.ndarray, dt: float,
                 robot: RobotModel | None = None) -> np.ndarray:
        """Torque (N·m) for this sample from the reference and the measured state; integrates e over dt."""
        e = q_ref - q
        tau = self.kp * e + self.kd * (qd_ref - qd) + self.ki * self._integral
        self._integral = self._integral + e * dt
        if self.gravity_compensation and robot is not None:
            tau = tau + robot.gravity(q)
        return tau

    def describe(self) -> dict[str, object]:
        """Gains as JSON-ready lists."""
        return {"kp": self.kp.tolist(), "kd": self.kd.tolist(), "ki": self.ki.tolist(),
                "gravity_compensation": self.gravity_compensation}
