"""Implicit (backward) Euler step of the signed-power observers — the NumPy mirror of ``fto_core.c``.

Based on the implicit discretisation of sliding-mode and homogeneous systems: V. Acary and B. Brogliato,
"Implicit Euler numerical scheme and chattering-free implementation of sliding mode systems", Systems &
Control Letters 59 (2010) 284–293; A. Polyakov, D. Efimov and B. Brogliato, "Consistent discretization of
finite-time and fixed-time stable systems", SIAM J. Control Optim. 57 (2019) 78–103; B. Brogliato,
A. Polyakov and D. Efimov, "The implicit discretization of the super-twisting sliding-mode control
algorithm", IEEE Trans. Autom. Control 65 (2020) 3707–3713.

Derivation (per joint; y the measured state the observer tracks, u the known input, both held over the
step h; e = y − z₁):

- FTO, ESO (y = p, u = τ_p) and FTO_reduced (y = q̇, u = M⁻¹τ_a)::

      z₁⁺ = z₁ + h (z₂⁺ + u + K₁⌈e⁺⌋^α),  z₂⁺ = z₂ + h K₂⌈e⁺⌋^(2α−1),  e⁺ = y − z₁⁺
      ⇒  e⁺ + hK₁⌈e⁺⌋^α + h²K₂⌈e⁺⌋^(2α−1) = r,  r = y − z₁ − h z₂ − h u  (N·m·s, or rad/s)

- FTO_basic (y = q)::

      e⁺ + hK₁⌈e⁺⌋^α + h²K₂⌈e⁺⌋^(2α−1) + h³K₃⌈e⁺⌋^(3α−2) = y − z₁ − h z₂ − h² z₃ − h² u
      z₃⁺ = z₃ + hK₃⌈e⁺⌋^(3α−2),  z₂⁺ = z₂ + h (z₃⁺ + u + K₂⌈e⁺⌋^(2α−1)),  z₁⁺ = y − e⁺

- STA (Brogliato, Polyakov & Efimov 2020), sgn taken as the set-valued Sgn::

      (1 + hT₂ + h²S₂) e⁺ + hT₁⌈e⁺⌋^½ + h²S₁ ν = r,  ν ∈ Sgn(e⁺)
      |r| ≤ h²S₁ ⇒ e⁺ = 0, ν = r / (h²S₁);  else ν = sgn r and |e⁺| solves the equation with |r| − h²S₁
      σ⁺ = σ + h (S₁ν + S₂e⁺),  p̂⁺ = p − e⁺

The left side is odd, continuous, strictly increasing and ≥ |e| in magnitude: one root, of the sign of r,
with |e⁺| ≤ |r|. So the step is consistent (backward Euler: first order, → the continuous observer as
h → 0), never overshoots e = 0 (no chattering; near 0 the lowest power dominates and the error contracts
super-linearly), keeps the exact steady state e = 0, z₂ = d of a constant disturbance d on a moving arm
for any h, and needs no sub-steps. α = 1 (ESO) is linear: e⁺ = r / (1 + hK₁ + h²K₂).

:func:`implicit_root` is the scalar solver: Newton on G(L) = log Σ cᵢ e^(aᵢL) − log r with L = log x,
convex and increasing, started above the root at L₀ = minᵢ log(r / cᵢ) / aᵢ, so it decreases
monotonically to the root; it stops after a step ≤ :data:`STEP_TOL`, a step that does not decrease L, or
:data:`MAX_ITER` iterations — the same rule, in the same order of operations, as ``implicit_root`` in C.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import spow

#: Newton iterations at most (fto_core.c FTO_IMPLICIT_MAX_ITER); 4–8 are used in practice.
MAX_ITER = 60
#: Stop after a Newton step in log x at most this large (FTO_IMPLICIT_STEP_TOL): ~1e-17 relative left.
STEP_TOL = 1e-9


def implicit_root(r: np.ndarray, coefs: Sequence[np.ndarray | float], expos: Sequence[float]) -> np.ndarray:
    """x ≥ 0 with Σᵢ cᵢ x^(aᵢ) = r, element-wise (r ≥ 0; cᵢ > 0; 0 < aᵢ ≤ 1); 0 where r ≤ 0.

    The terms cᵢ x^(aᵢ) are computed for every i at once ([k, *r.shape] arrays) and summed in the order
    i = 0, 1, …: element by element the same operations as one term at a time."""
    r = np.asarray(r, dtype=float)
    pos = r > 0.0
    if all(a == 1.0 for a in expos):
        csum = np.zeros(r.shape)
        for ci in coefs:
            csum = csum + np.asarray(ci, dtype=float)
        return np.where(pos, r / np.where(pos, csum, 1.0), 0.0)
    k = len(expos)
    c = np.empty((k, *r.shape))
    for i, ci in enumerate(coefs):
        c[i] = ci
    a = np.asarray(expos, dtype=float).reshape((k,) + (1,) * r.ndim)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        lr = np.log(np.where(pos, r, 1.0))
        L = np.minimum.reduce((lr - np.log(c)) / a, axis=0, initial=np.inf)
        active = pos.copy()
        for _ in range(MAX_ITER):
            if not active.any():
                break
            terms = c * np.exp(a * L)
            g = np.add.reduce(terms, axis=0)
            dg = np.add.reduce(a * terms, axis=0)
            ok = active & (g > 0.0) & (dg > 0.0) & np.isfinite(g)
            step = (np.log(g) - lr) * g / dg
            go = ok & (step > 0.0)
            L = np.where(go, L - step, L)
            active = go & ~(step <= STEP_TOL)
        return np.where(pos, np.exp(L), 0.0)


def implicit_error(r: np.ndarray, coefs: Sequence[np.ndarray | float], expos: Sequence[float]) -> np.ndarray:
    """e with Σᵢ cᵢ ⌈e⌋^(aᵢ) = r (odd in r), element-wise."""
    x = implicit_root(np.abs(r), coefs, expos)
    return np.where(r < 0.0, -x, x)


def step_second_order(z: np.ndarray, y: np.ndarray, u: np.ndarray, h: float, k1: np.ndarray, k2: np.ndarray,
                      alpha: float) -> np.ndarray:
    """FTO / ESO / FTO_reduced: z = [z₁, z₂] after one implicit step of h s tracking y with input u."""
    b = 2 * alpha - 1
    r = y - z[0] - h * z[1] - h * u
    e = implicit_error(r, [1.0, h * k1, h * h * k2], [1.0, alpha, b])
    return np.array([y - e, z[1] + h * k2 * spow(e, b)])


def step_third_order(z: np.ndarray, y: np.ndarray, u: np.ndarray, h: float, k1: np.ndarray, k2: np.ndarray,
                     k3: np.ndarray, alpha: float) -> np.ndarray:
    """FTO_basic: z = [z₁, z₂, z₃] after one implicit step of h s tracking the position y with input u."""
    b, c = 2 * alpha - 1, 3 * alpha - 2
    hh = h * h
    r = y - z[0] - h * z[1] - hh * z[2] - hh * u
    e = implicit_error(r, [1.0, h * k1, hh * k2, hh * h * k3], [1.0, alpha, b, c])
    z3 = z[2] + h * k3 * spow(e, c)
    z2 = z[1] + h * (z3 + u + k2 * spow(e, b))
    return np.array([y - e, z2, z3])


def step_super_twisting(z: np.ndarray, y: np.ndarray, u: np.ndarray, h: float, t1: np.ndarray, t2: np.ndarray,
                        s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """STA: z = [p̂, σ] after one implicit step of h s (set-valued sgn, Brogliato, Polyakov & Efimov 2020)."""
    hh = h * h
    r = y - z[0] - h * z[1] - h * u
    th = hh * s1
    inside = np.abs(r) <= th
    nu = np.where(inside, r / th, np.sign(r))
    mag = implicit_root(np.where(inside, 0.0, np.abs(r) - th), [1.0 + h * t2 + hh * s2, h * t1], [1.0, 0.5])
    e = np.where(inside, 0.0, nu * mag)
    return np.array([y - e, z[1] + h * (s1 * nu + s2 * e)])
