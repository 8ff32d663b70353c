"""The paper's 2-link planar arm in a vertical plane with point masses at the link ends (Section 4).

``M = [[θ₁+2θ₂c₂, θ₃+θ₂c₂], [θ₃+θ₂c₂, θ₃]]``, ``C = −θ₂ s₂ [[q̇₂, q̇₁+q̇₂], [−q̇₁, 0]]`` (Christoffel form,
so Ṁ − 2C is skew), ``G = [θ₄c₁ + θ₅c₁₂, θ₅c₁₂]`` with θ₁ = l₂²m₂ + l₁²(m₁+m₂), θ₂ = l₁l₂m₂,
θ₃ = l₂²m₂, θ₄ = (m₁+m₂)l₁g₀, θ₅ = m₂l₂g₀. Angles are measured from the horizontal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import ParameterError
from .base import Friction, RigidBodyModel

if TYPE_CHECKING:
    from ..observers.terms import Family


@dataclass(frozen=True)
class Planar2Params:
    """Link lengths l1, l2 (m), point masses m1, m2 (kg), gravity g0 (m/s²)."""

    l1: float = 0.5
    l2: float = 0.25
    m1: float = 0.5
    m2: float = 0.25
    g0: float = 9.81

    def theta(self) -> tuple[float, float, float, float, float]:
        """The paper's θ₁ … θ₅ (kg·m², kg·m², kg·m², N·m, N·m)."""
        l1, l2, m1, m2, g0 = self.l1, self.l2, self.m1, self.m2, self.g0
        return (l2**2 * m2 + l1**2 * (m1 + m2), l1 * l2 * m2, l2**2 * m2, (m1 + m2) * l1 * g0, m2 * l2 * g0)


class Planar2Link(RigidBodyModel):
    """The paper's point-mass 2-link arm, optionally with Coulomb + viscous friction per joint."""

    def __init__(self, params: Planar2Params | None = None, friction: Friction | None = None,
                 joint_names: Sequence[str] = ("joint1", "joint2")) -> None:
        self.params = params or Planar2Params()
        p = self.params
        for name in ("l1", "l2", "m1", "m2"):
            value = getattr(p, name)
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"planar2: {name} must be finite and > 0, got {value}")
        if not np.isfinite(p.g0) or p.g0 < 0:
            raise ParameterError(f"planar2: g0 must be finite and >= 0, got {p.g0}")
        self.joint_names = tuple(joint_names)
        if len(self.joint_names) != 2:
            raise ParameterError(f"planar2: needs 2 joint names, got {list(self.joint_names)}")
        self.friction = friction or Friction.none(2)
        self._th = p.theta()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), kg·m², shape [..., 2, 2]."""
        q = np.asarray(q, dtype=float)
        t1, t2, t3, _, _ = self._th
        c2 = np.cos(q[..., 1])
        m = np.empty(q.shape[:-1] + (2, 2))
        m[..., 0, 0] = t1 + 2 * t2 * c2
        m[..., 0, 1] = m[..., 1, 0] = t3 + t2 * c2
        m[..., 1, 1] = t3
        return m

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇), kg·m²/s, Christoffel form, shape [..., 2, 2]."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        h = -self._th[1] * np.sin(q[..., 1])
        c = np.empty(np.broadcast_shapes(q.shape, qd.shape)[:-1] + (2, 2))
        c[..., 0, 0] = h * qd[..., 1]
        c[..., 0, 1] = h * (qd[..., 0] + qd[..., 1])
        c[..., 1, 0] = -h * qd[..., 0]
        c[..., 1, 1] = 0.0
        return c

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), N·m, shape [..., 2]."""
        q = np.asarray(q, dtype=float)
        _, _, _, t4, t5 = self._th
        c12 = np.cos(q[..., 0] + q[..., 1])
        g = np.empty(q.shape)
        g[..., 0] = t4 * np.cos(q[..., 0]) + t5 * c12
        g[..., 1] = t5 * c12
        return g

    def observer_terms(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                       families: Sequence[Family]) -> Any:
        """The observer terms (:class:`~fto_fmi.observers.ObserverTerms`) of ``families`` for [N, 2] arrays:
        one C call to the compiled arm (``fto_arm_terms``, what the FtoObserver FMU and the live listener
        compute, bit for bit); the NumPy term methods above for a subclass or without the compiled core."""
        from ..observers.terms import terms_by_methods

        target = self.c_terms()
        if target is None:
            return terms_by_methods(self, t, q, qd, tau, families)
        from ..sample_step import arm_observer_terms

        return arm_observer_terms(target[1], t, q, qd, tau, families)

    def c_terms(self) -> tuple[str, Any] | None:
        """("arm", the C arm's parameters) for the compiled core, or None (a subclass, or no compiled core)."""
        if type(self) is not Planar2Link:
            return None
        cached = getattr(self, "_c_arm", False)
        if cached is False:
            from ..errors import CoreError

            try:
                from ..sample_step import arm_target

                cached = arm_target(self.params, self.friction)
            except CoreError:
                cached = None
            self._c_arm = cached
        return cast("tuple[str, Any] | None", cached)  # _c_arm is set above only: arm_target's or None
