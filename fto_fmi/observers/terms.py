"""The per-sample robot terms the observers consume, computed vectorised from a RobotModel.

Momentum family (GMO, ESO, FTO, STA): ``p = M(q) q̇`` (N·m·s) and ``τ_p = τ + Cᵀq̇ − G − τ_f`` (N·m).
Velocity family (FTO_reduced, FTO_basic, NDOB): ``q`` (rad), ``q̇`` (rad/s), ``τ_a = τ − Cq̇ − G − τ_f``
(N·m), ``M`` (kg·m²) and ``M⁻¹``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import ParameterError
from ..robots.base import RobotModel
from ..samples import JointSamples

Family = Literal["momentum", "velocity"]
FAMILIES: tuple[Family, ...] = ("momentum", "velocity")


@dataclass(frozen=True)
class ObserverTerms:
    """Robot terms at N sample times; fields of a family not asked for are None."""

    t: np.ndarray
    p: np.ndarray | None = None
    tau_p: np.ndarray | None = None
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    tau_a: np.ndarray | None = None
    M: np.ndarray | None = None
    Minv: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n(self) -> int:
        """Number of joints."""
        for arr in (self.p, self.q):
            if arr is not None:
                return int(arr.shape[1])
        raise ValueError("ObserverTerms holds no family")

    def has(self, family: Family) -> bool:
        """Whether the terms of ``family`` are present."""
        return (self.p is not None) if family == "momentum" else (self.M is not None)

    def row(self, k: int) -> ObserverTerms:
        """The terms of sample k as 1-D (and [n, n]) arrays; ``t`` becomes a 0-d array."""
        row = object.__new__(ObserverTerms)
        # the fields set directly: the frozen dataclass's __init__ sets each through object.__setattr__, twice
        # the cost of a row (10 -> 5 µs), and the reference loop takes one row per sample
        out = row.__dict__
        for name, a in self.__dict__.items():
            out[name] = None if a is None else a[k]
        return row

    def slice(self, index: slice) -> ObserverTerms:
        """The terms of a contiguous range of samples."""
        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]
        return ObserverTerms(self.t[index], pick(self.p), pick(self.tau_p), pick(self.q), pick(self.qd),
                             pick(self.tau_a), pick(self.M), pick(self.Minv))


def _inverse(m: np.ndarray, t: np.ndarray) -> np.ndarray:
    """M⁻¹ per sample; a singular M (a joint that moves no mass) is an error naming the first sample."""
    try:
        return np.linalg.inv(m)
    except np.linalg.LinAlgError:
        bad = int(np.argmax(np.abs(np.linalg.det(m)) <= np.finfo(float).tiny))
        raise ParameterError(
            f"the robot's mass matrix is singular (first at t={float(t[bad]):.6f} s): a joint moves no mass; "
            "drop it from the model (--joints) or use a momentum-family observer (GMO, ESO, FTO, STA)"
        ) from None


def compute_terms(robot: RobotModel, samples: JointSamples,
                  families: Iterable[Family] = FAMILIES) -> ObserverTerms:
    """The terms of ``families`` for every sample of ``samples`` (joints in the robot's order)."""
    return terms_from_arrays(robot, samples.t, samples.q, samples.qd, samples.tau, families)


def terms_from_arrays(robot: RobotModel, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                      families: Iterable[Family] = FAMILIES) -> ObserverTerms:
    """The terms of ``families`` from already validated arrays: t [N] s, q [N, n] rad, q̇ [N, n] rad/s,
    τ [N, n] N·m (the per-sample path of the live listener uses this without building JointSamples).
    A robot with an ``observer_terms`` method (a URDF robot on the C terms) computes them itself."""
    fast = getattr(robot, "observer_terms", None)
    if fast is not None:
        return fast(t, q, qd, tau, tuple(families))  # type: ignore[no-any-return]
    return terms_by_methods(robot, t, q, qd, tau, families)


def terms_by_methods(robot: RobotModel, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     families: Iterable[Family] = FAMILIES) -> ObserverTerms:
    """The terms of ``families`` from the robot's term methods (momentum, tau_p, mass_matrix, tau_a)."""
    fams = set(families)
    fields: dict[str, np.ndarray] = {}
    if "momentum" in fams:
        fields["p"] = robot.momentum(q, qd)
        fields["tau_p"] = robot.tau_p(q, qd, tau)
    if "velocity" in fams:
        m = robot.mass_matrix(q)
        fields.update(q=q, qd=qd, tau_a=robot.tau_a(q, qd, tau), M=m, Minv=_inverse(m, t))
    return ObserverTerms(t, **fields)
