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


def column_sums(x: np.ndarray) -> np.ndarray:
    """``np.sum(x, axis=0)`` of x [N, n], N·m or any unit, several times faster on long, narrow arrays.

    NumPy reduces a C-contiguous [N, n > 1] float64 array over its rows one row after another (no pairwise
    summation across rows: the inner loop runs along a row), which is what ``np.cumsum`` does along one
    column, without the per-row loop overhead; so each column's sum is taken that way (the same additions
    in the same order). Other arrays go to ``np.sum``."""
    x = np.asarray(x)
    if x.ndim != 2 or x.shape[1] < 2 or x.shape[0] == 0 or x.dtype != np.float64 or not x.flags.c_contiguous:
        return np.sum(x, axis=0)
    scratch = np.empty(x.shape[0])
    return np.array([np.cumsum(x[:, j], out=scratch)[-1] for j in range(x.shape[1])])


def column_max(x: np.ndarray) -> np.ndarray:
    """``x.max(axis=0)`` of x [N, n] (N >= 1), one column at a time (a maximum does not depend on order;
    NaN propagates alike)."""
    x = np.asarray(x)
    if x.ndim != 2 or x.shape[0] == 0:
        return x.max(axis=0)
    return np.array([np.max(x[:, j]) for j in range(x.shape[1])], dtype=x.dtype)


def column_std(x: np.ndarray) -> np.ndarray:
    """``np.std(x, axis=0)`` of x [N, n] (N >= 1) by NumPy's own steps — mean = sum / N, then the mean of
    the squared deviations, then the square root — with the sums of :func:`column_sums`."""
    x = np.asarray(x)
    if x.ndim != 2 or x.shape[0] == 0 or x.dtype != np.float64:
        return np.std(x, axis=0)
    n = x.shape[0]
    mean = column_sums(x) / n
    dev = np.subtract(x, mean)
    np.square(dev, out=dev)
    return np.sqrt(column_sums(dev) / n)


def rmse(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Root-mean-square error per joint, N·m."""
    err = _masked(np.subtract(estimate, reference), mask)
    np.multiply(err, err, out=err)  # err**2, in place (err is a fresh array either way)
    if err.shape[0] == 0:
        return np.sqrt(np.mean(err, axis=0))  # NaN with NumPy's warning, as before
    return np.sqrt(column_sums(err) / err.shape[0])  # np.mean(err, axis=0)


def peak_error(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Largest absolute error per joint, N·m."""
    err = np.subtract(estimate, reference)
    np.abs(err, out=err)
    return column_max(_masked(err, mask))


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


#: s after the first sample from which :func:`residual_noise_std` measures by default
NOISE_START = 0.1


def residual_noise_std(estimate: np.ndarray, reference: np.ndarray, t: np.ndarray,
                       start: float = NOISE_START) -> np.ndarray:
    """Std of the estimate on the disturbance-free samples ``start`` s after the first sample, per joint, N·m."""
    mask = quiet_mask(reference, t) & (t >= t[0] + start)
    if not mask.any():
        return np.full(estimate.shape[1], np.nan)
    return column_std(_masked(np.subtract(estimate, reference), mask))


def settling_time(estimate: np.ndarray, reference: np.ndarray, t: np.ndarray, onset: float,
                  band: float) -> float:
    """Time after ``onset`` (s) until |error| stays within ``band`` N·m for good (NaN if never)."""
    err = np.abs(estimate - reference)
    t = np.asarray(t)
    if t.size and t[0] >= onset:  # every sample is after the onset (t increases)
        outside = np.flatnonzero(err > band)
    else:
        outside = np.flatnonzero((t >= onset) & (err > band))
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return float("nan") if last == len(t) - 1 else float(t[last + 1] - onset)


def settling_times(estimate: np.ndarray, reference: np.ndarray, t: np.ndarray, starts: np.ndarray,
                   stops: np.ndarray, bands: np.ndarray) -> np.ndarray:
    """:func:`settling_time` of many windows of one joint at once: for window i, samples
    [starts[i], stops[i]) of estimate/reference [N] (N·m) at times t [N] (s), with the onset at its first
    sample t[starts[i]] and the band bands[i] (N·m): 0.0 when |error| never leaves the band there, NaN when
    it is outside at the window's last sample, else the time from the onset to the sample after the last
    one outside. The windows are sorted and do not overlap (a joint's episodes and the spans between them).
    One pass over the samples the windows cover instead of a call per window."""
    starts = np.asarray(starts, dtype=np.int64)
    stops = np.asarray(stops, dtype=np.int64)
    bands = np.asarray(bands, dtype=np.float64)
    out = np.zeros(starts.size)
    if starts.size == 0:
        return out
    if (stops < starts).any() or (starts[1:] < stops[:-1]).any():
        raise ValueError("settling windows must be sorted and must not overlap")
    lo, hi = int(starts[0]), int(stops[-1])
    err = np.subtract(estimate[lo:hi], reference[lo:hi])
    np.abs(err, out=err)
    outside = np.zeros(hi - lo, dtype=bool)
    for a, b, band in zip((starts - lo).tolist(), (stops - lo).tolist(), bands.tolist(), strict=True):
        np.greater(err[a:b], band, out=outside[a:b])  # (NaN: not outside, as in settling_time)
    where = np.flatnonzero(outside) + lo
    # the last sample outside before each window's stop, if it lies in the window
    k = np.searchsorted(where, stops, side="left") - 1
    last = np.where(k >= 0, where[np.maximum(k, 0)] if where.size else -1, -1)
    found = last >= starts
    at_end = found & (last == stops - 1)
    settled = found & ~at_end
    out[at_end] = np.nan
    t = np.asarray(t)
    out[settled] = t[last[settled] + 1] - t[starts[settled]]
    return out


def error_scores(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None,
                 quiet: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(:func:`rmse`, :func:`peak_error` on ``mask``, :func:`residual_noise_std`) of one estimate [N, n]
    (N·m) in one go; ``quiet`` [N] is ``residual_noise_std``'s sample selection
    (``quiet_mask(reference, t) & (t >= t[0] + start)``), the same for every estimate of a record. The same
    operations on the same values in the same order as the three functions: the same numbers. With two or
    more joints each joint's error is one contiguous column (a subtraction of the two columns, then its
    selections): the element-wise steps and :func:`column_sums`' sequential sums of it are those of the
    [N, n] arrays, with less memory touched."""
    est, ref = np.asarray(estimate), np.asarray(reference)
    keep = mask if mask is not None and not mask.all() else None
    rows = est.shape[0] if keep is None else int(np.count_nonzero(keep))
    if (est.ndim != 2 or est.shape != ref.shape or est.shape[1] < 2 or rows == 0 or est.dtype != np.float64
            or ref.dtype != np.float64):
        return _error_scores_rows(est, ref, mask, quiet)
    n = est.shape[1]
    some_quiet = bool(quiet.any())
    all_quiet = some_quiet and bool(quiet.all())
    rms, peak, noise = np.empty(n), np.empty(n), np.full(n, np.nan)
    err = np.empty(est.shape[0])
    work = np.empty(rows)
    scratch = np.empty(max(rows, est.shape[0]))
    for j in range(n):
        np.subtract(est[:, j], ref[:, j], out=err)
        if some_quiet:  # column_std of the quiet rows: mean = sum / N, mean square deviation, root
            sel_q = err if all_quiet else err[quiet]
            m = sel_q.shape[0]
            mean = np.cumsum(sel_q, out=scratch[:m])[-1] / m
            dev = np.subtract(sel_q, mean, out=scratch[:m])
            np.square(dev, out=dev)
            noise[j] = np.sqrt(np.cumsum(dev, out=dev)[-1] / m)
        sel = err if keep is None else err[keep]
        np.abs(sel, out=work)
        peak[j] = np.max(work)
        np.multiply(sel, sel, out=work)
        rms[j] = np.cumsum(work, out=work)[-1]
    return np.sqrt(rms / rows), peak, noise


def _error_scores_rows(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None,
                       quiet: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`error_scores` on the [N, n] arrays as they are (one joint, no sample kept, other dtypes)."""
    err = np.subtract(estimate, reference)
    if quiet.any():
        noise = column_std(_masked(err, quiet))
    else:
        noise = np.full(err.shape[1], np.nan)
    sel = _masked(err, mask)
    work = sel if sel is not err else np.empty_like(err)
    np.abs(sel, out=work)
    peak = column_max(work)
    np.multiply(sel, sel, out=work)  # (when work is sel, it holds |error| now: its square is the same)
    if work.shape[0] == 0:
        return np.sqrt(np.mean(work, axis=0)), peak, noise  # NaN with NumPy's warning, as rmse
    return np.sqrt(column_sums(work) / work.shape[0]), peak, noise
