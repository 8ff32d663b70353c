"""Scores of an estimate against a reference external torque (both [N, n], N·m, at times t [N] s)."""

from __future__ import annotations

import numpy as np


def window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    """Boolean mask of start <= t <= end (all samples when window is None)."""
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window[0]) & (t <= window[1])


def _masked(err: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """``err[mask]`` (rows), or ``err`` itself when the mask keeps every row (no copy)."""
    if mask is None or mask.all():
        return err
    return err[mask]


def rmse(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Root-mean-square error per joint, N·m."""
    err = _masked(np.subtract(estimate, reference), mask)
    np.multiply(err, err, out=err)  # err**2, in place (err is a fresh array either way)
    return np.sqrt(np.mean(err, axis=0))


def peak_error(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Largest absolute error per joint, N·m."""
    err = np.subtract(estimate, reference)
    np.abs(err, out=err)
    return _masked(err, mask).max(axis=0)


def quiet_mask(reference: np.ndarray, t: np.ndarray, settle: float = 0.1) -> np.ndarray:
    """Samples where no joint has had a disturbance for ``settle`` s (and none acts now)."""
    reference = np.asarray(reference)
    if reference.ndim == 2:  # np.any(reference != 0.0, axis=1), one column at a time
        active = np.zeros(reference.shape[0], dtype=bool)
        for j in range(reference.shape[1]):
            active |= reference[:, j] != 0.0
    else:
        active = np.any(reference != 0.0, axis=1)
    quiet = ~active
    if active.any() and settle > 0:
        last_on = np.where(active, t, -np.inf)
        last_on = np.maximum.accumulate(last_on)
        quiet &= (t - last_on) >= settle
    return quiet


def residual_noise_std(estimate: np.ndarray, reference: np.ndarray, t: np.ndarray,
                       start: float = 0.1) -> np.ndarray:
    """Std of the estimate on the disturbance-free samples ``start`` s after the first sample, per joint, N·m."""
    mask = quiet_mask(reference, t) & (t >= t[0] + start)
    if not mask.any():
        return np.full(estimate.shape[1], np.nan)
    return np.std(_masked(np.subtract(estimate, reference), mask), axis=0)


def settling_time(estimate: np.ndarray, reference: np.ndarray, t: np.ndarray, onset: float,
                  band: float) -> float:
    """Time after ``onset`` (s) until |error| stays within ``band`` N·m for good (NaN if never)."""
    err = np.abs(estimate - reference)
    after = t >= onset
    outside = np.flatnonzero(after & (err > band))
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return float("nan") if last == len(t) - 1 else float(t[last + 1] - onset)
