"""Synthetic observer terms shared by the core's tests (no robot model: random but well-posed signals)."""

from __future__ import annotations

import numpy as np

from fto_fmi.observers import ObserverTerms


def random_terms(n: int, rows: int, seed: int) -> ObserverTerms:
    """Terms of an n-joint robot over ``rows`` samples at irregular 0.5–1.5 ms steps: smooth signals and a
    random symmetric positive-definite inertia (with its inverse) per sample."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, rows))
    base = rng.standard_normal((rows, n)).cumsum(axis=0) * 0.01
    a = rng.standard_normal((rows, n, n)) * 0.1
    m = a @ np.swapaxes(a, 1, 2) + np.eye(n)
    return ObserverTerms(t, base, np.sin(base), base, np.cos(base), rng.standard_normal((rows, n)), m,
                         np.linalg.inv(m))
