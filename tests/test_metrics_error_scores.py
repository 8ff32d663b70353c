"""metrics.error_scores (RMSE, peak error and residual noise σ from one error array, the quiet samples
given once per record) equals rmse, peak_error and residual_noise_std called one by one — the same NumPy
operations in the same order on the same machine, so equal bit for bit — with a mask keeping every sample,
part of them (none: the same error), and a reference with no quiet sample."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.metrics import NOISE_START, error_scores, peak_error, quiet_mask, residual_noise_std, rmse


def _record(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = 20_000
    t = np.arange(n) * 1e-3
    ref = np.zeros((n, 3))
    for j in range(3):
        for k0 in rng.integers(0, n - 500, 8):
            ref[k0:k0 + rng.integers(50, 500), j] = rng.normal(0, 4)
    est = ref + rng.normal(0, 0.05, (n, 3))
    return t, est, ref


@pytest.mark.parametrize("mask_kind", ["all", "part", "none"])
def test_equals_the_three_functions(mask_kind: str) -> None:
    t, est, ref = _record(4)
    mask = {"all": np.ones(t.size, dtype=bool), "part": (t > 2.0) & (t < 15.0),
            "none": np.zeros(t.size, dtype=bool)}[mask_kind]
    quiet = quiet_mask(ref, t) & (t >= t[0] + NOISE_START)
    if mask_kind == "none":  # no sample to score: peak_error's error (NumPy's max of nothing), as before
        with pytest.raises(ValueError):
            peak_error(est, ref, mask)
        with pytest.raises(ValueError):
            error_scores(est, ref, mask, quiet)
        return
    got = error_scores(est, ref, mask, quiet)
    want_rmse = rmse(est, ref, mask)
    assert np.array_equal(got[0], want_rmse)
    assert np.array_equal(got[1], peak_error(est, ref, mask))
    assert np.array_equal(got[2], residual_noise_std(est, ref, t))


def test_no_quiet_sample_gives_nan_noise() -> None:
    t, est, _ref = _record(5)
    ref = np.ones_like(est)  # a disturbance everywhere: no quiet sample
    quiet = quiet_mask(ref, t) & (t >= t[0] + NOISE_START)
    _rms, _peak, noise = error_scores(est, ref, np.ones(t.size, dtype=bool), quiet)
    assert np.isnan(noise).all() and np.isnan(residual_noise_std(est, ref, t)).all()
