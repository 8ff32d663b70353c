"""RobotModel: the rigid-body terms the observers need, vectorised over N samples.

Model: ``M(q) q̈ + C(q, q̇) q̇ + G(q) + τ_f(q̇) = τ + τ_d`` with ``Ṁ = C + Cᵀ`` and
``τ_f = F_c sgn(q̇) + F_v q̇``. Every method takes arrays of shape [..., n] (q in rad, q̇ in rad/s,
τ in N·m) and returns [..., n] or [..., n, n].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError


@dataclass(frozen=True)
class Friction:
    """Per-joint friction ``τ_f = Fc sgn(q̇) + Fv q̇``; Fc in N·m, Fv in N·m·s/rad."""

    fc: np.ndarray
    fv: np.ndarray

    @classmethod
    def none(cls, n: int) -> Friction:
        """No friction on n joints."""
        return cls(np.zeros(n), np.zeros(n))

    @classmethod
    def of(cls, n: int, fc: float | Sequence[float] = 0.0, fv: float | Sequence[float] = 0.0) -> Friction:
        """Friction from scalars (same on every joint) or length-n sequences; values must be >= 0."""
        fc_a = np.broadcast_to(np.asarray(fc, dtype=float), (n,)).copy()
        fv_a = np.broadcast_to(np.asarray(fv, dtype=float), (n,)).copy()
        if (fc_a < 0).any() or (fv_a < 0).any() or not np.isfinite(fc_a).all() or not np.isfinite(fv_a).all():
            raise ParameterError(f"friction must be finite and >= 0, got Fc={fc_a}, Fv={fv_a}")
        return cls(fc_a, fv_a)

    def torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque τ_f(q̇), N·m."""
        return self.fc * np.sign(qd) + self.fv * qd


@runtime_checkable
class RobotModel(Protocol):
    """What every robot gives the observers and the simulated arm."""

    joint_names: tuple[str, ...]

    @property
    def n(self) -> int: ...
    def mass_matrix(self, q: np.ndarray) -> np.ndarray: ...
    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...
    def gravity(self, q: np.ndarray) -> np.ndarray: ...
    def friction_torque(self, qd: np.ndarray) -> np.ndarray: ...
    def momentum(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...
    def coriolis_t_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...
    def coriolis_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...
    def tau_p(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray: ...
    def tau_a(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray: ...
    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray: ...


class RigidBodyModel:
    """Derived terms from ``mass_matrix``, ``coriolis_matrix``, ``gravity`` and ``friction``.

    Subclasses set ``joint_names`` and ``friction`` and implement the first three; they may override the
    derived products where their library computes them faster.
    """

    joint_names: tuple[str, ...]
    friction: Friction

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def gravity(self, q: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """τ_f(q̇), N·m."""
        return self.friction.torque(np.asarray(qd, dtype=float))

    def momentum(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Generalised momentum p = M(q) q̇, N·m·s."""
        return np.einsum("...ij,...j->...i", self.mass_matrix(q), qd)

    def coriolis_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇, N·m."""
        return np.einsum("...ij,...j->...i", self.coriolis_matrix(q, qd), qd)

    def coriolis_t_qd(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Cᵀ(q, q̇) q̇, N·m."""
        return np.einsum("...ji,...j->...i", self.coriolis_matrix(q, qd), qd)

    def tau_p(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ_p = τ + Cᵀq̇ − G − τ_f, N·m (so that ṗ = τ_p + τ_d)."""
        return tau + self.coriolis_t_qd(q, qd) - self.gravity(q) - self.friction_torque(qd)

    def tau_a(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """τ_a = τ − Cq̇ − G − τ_f, N·m (so that M q̈ = τ_a + τ_d)."""
        return tau - self.coriolis_qd(q, qd) - self.gravity(q) - self.friction_torque(qd)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹(τ − Cq̇ − G − τ_f) for the total joint torque τ (include τ_d in it), rad/s²."""
        return np.linalg.solve(self.mass_matrix(q), self.tau_a(q, qd, tau)[..., None])[..., 0]
