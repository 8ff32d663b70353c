"""NumPy reference observers: identities, convergence properties, the finite-time floor, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fto_fmi.errors import ParameterError
from fto_fmi.observers import (
    OBSERVERS,
    ObserverTerms,
    ReferenceStream,
    canonical_name,
    compute_terms,
    make_observer,
    run_reference,
)
from fto_fmi.sim import SimRun, Step, paper_scenario

DT = 1e-3


def momentum_terms(d: np.ndarray, drift: np.ndarray, seconds: float = 3.0) -> ObserverTerms:
    """Exact momentum-family terms of a body under a constant disturbance d: ṗ = τ_p + d, τ_p = drift − d.

    ``drift`` = ṗ: zero for an arm held at rest against the disturbance, non-zero for a moving momentum.
    """
    t = np.arange(int(round(seconds / DT)) + 1) * DT
    p = np.array([0.1, -0.2]) + drift * t[:, None]
    return ObserverTerms(t, p=p, tau_p=np.tile(drift - d, (len(t), 1)))


def settle_time(err: np.ndarray, t: np.ndarray, tol: float) -> float:
    """First time after which max |err| <= tol for good (inf if never)."""
    bad = np.flatnonzero(np.abs(err).max(axis=1) > tol)
    if bad.size == 0:
        return float(t[0])
    return math.inf if bad[-1] == len(t) - 1 else float(t[bad[-1] + 1])


def test_registry_knows_every_observer_of_the_design_table() -> None:
    assert list(OBSERVERS) == ["GMO", "ESO", "FTO", "FTO_reduced", "FTO_basic", "NDOB", "STA"]
    assert canonical_name("fto-reduced") == "FTO_reduced"
    assert canonical_name(" eso ") == "ESO"
    with pytest.raises(ParameterError, match="unknown observer 'kalman'"):
        canonical_name("kalman")


def test_fto_with_alpha_one_is_exactly_the_eso(paper_run: SimRun) -> None:
    robot = paper_scenario().robot()
    terms = compute_terms(robot, paper_run.samples, {"momentum"})
    fto = run_reference(make_observer("FTO", 2, alpha=1.0), terms)
    eso = run_reference(make_observer("ESO", 2), terms)
    assert np.array_equal(fto, eso)
    assert not np.array_equal(fto, run_reference(make_observer("FTO", 2, alpha=0.9), terms))


def test_gmo_is_a_first_order_filter_of_a_constant_disturbance() -> None:
    d = np.array([5.5, -2.0])
    k = 50.0
    terms = momentum_terms(d, drift=np.array([0.4, 1.1]), seconds=0.5)
    r = run_reference(make_observer("GMO", 2, K=k), terms)
    t = terms.t[:, None]
    # the Euler recursion r[k+1] = (1 − hK) r[k] + hK d, solved exactly ...
    assert np.abs(r - d * (1 - (1 - DT * k) ** np.arange(len(t))[:, None])).max() < 1e-12
    # ... follows A(1 − e^{−Kt}) to first order in hK
    assert np.abs(r - d * (1 - np.exp(-k * t))).max() <= np.abs(d).max() * k * DT / 2


@pytest.mark.parametrize("alpha, max_step", [(0.9, None), (0.8, 1e-4)])
def test_fto_settles_below_1e6_in_finite_time_and_stays(alpha: float, max_step: float | None) -> None:
    d = np.array([5.5, -3.0])
    terms = momentum_terms(d, drift=np.zeros(2))
    est = run_reference(make_observer("FTO", 2, alpha=alpha), terms, max_step=max_step)
    ts = settle_time(est - d, terms.t, 1e-6)
    assert ts < 0.2, f"alpha={alpha}: not settled to 1e-6 N·m (settle time {ts})"
    assert np.abs(est - d)[terms.t >= ts].max() <= 1e-6


def test_fto_explicit_euler_alone_chatters_at_alpha_08() -> None:
    """Why alpha = 0.8 needs sub-steps at 1 ms: the one-step Euler map overshoots near e = 0."""
    d = np.array([5.5, -3.0])
    terms = momentum_terms(d, drift=np.zeros(2))
    est = run_reference(make_observer("FTO", 2, alpha=0.8), terms)
    floor = np.abs(est - d)[terms.t > 2.0].max()
    assert 1e-4 < floor < 5e-3


def test_fto_on_a_moving_momentum_is_exact_at_steady_state() -> None:
    d = np.array([5.5, -3.0])
    terms = momentum_terms(d, drift=np.array([2.0, -1.0]))
    est = run_reference(make_observer("FTO", 2, alpha=0.9), terms)
    assert np.abs(est - d)[terms.t > 1.0].max() < 1e-6


@pytest.mark.parametrize("name", ["STA", "NDOB", "GMO", "ESO", "FTO"])
def test_observers_converge_on_a_constant_disturbance(name: str) -> None:
    """Arm held at its start pose by the PID, a constant disturbance from 0.5 s, no noise, true velocity."""
    scen = paper_scenario()
    from dataclasses import replace

    from fto_fmi.sim import Noise

    held = replace(scen, q_end=scen.q_start, duration=2.5, noise=Noise(velocity="sensor"),
                   disturbances=(Step(0, 2.0, 0.5), Step(1, -1.0, 0.5)))
    run = held.run(seed=0)
    terms = compute_terms(held.robot(), run.samples)
    est = run_reference(make_observer(name, 2), terms)
    err = np.abs(est - run.tau_d)[run.samples.t > 2.0]
    assert err.max() < 0.06, f"{name}: error {err.max(axis=0)} N·m after 1.5 s"


@pytest.mark.parametrize("name", ["FTO", "FTO_reduced", "FTO_basic"])
def test_each_fto_variant_tracks_the_paper_disturbance(name: str, paper_run: SimRun) -> None:
    terms = compute_terms(paper_scenario().robot(), paper_run.samples)
    est = run_reference(make_observer(name, 2), terms)
    err = est - paper_run.tau_d
    rmse = np.sqrt((err**2).mean(axis=0))
    assert (rmse < [0.6, 0.2]).all(), f"{name}: RMSE {rmse}"
    quiet = paper_run.samples.t > 2.5
    assert (np.abs(err[quiet]).max(axis=0) < 0.5).all()


def test_stream_equals_batch_and_reset_reinitialises(paper_run: SimRun) -> None:
    terms = compute_terms(paper_scenario().robot(), paper_run.samples, {"momentum"})
    obs = make_observer("FTO", 2)
    batch = run_reference(obs, terms)
    stream = ReferenceStream(obs)
    half = len(terms) // 2
    first = stream.run(terms.slice(slice(0, half)))
    second = stream.run(terms.slice(slice(half, None)))
    assert np.array_equal(np.vstack([first, second]), batch)
    stream.reset()
    assert np.array_equal(stream.step(terms.row(0)), batch[0])


@pytest.mark.parametrize("name, params, message", [
    ("FTO", {"alpha": 0.5}, "0.5 < alpha <= 1"),
    ("FTO", {"alpha": 1.2}, "alpha"),
    ("FTO_reduced", {"alpha": 0.4}, "alpha"),
    ("FTO_basic", {"alpha": 0.66}, "0.6667 < alpha"),
    ("ESO", {"alpha": 0.9}, "takes no alpha"),
    ("GMO", {"K": 0.0}, "finite and > 0"),
    ("GMO", {"K": [50.0, -1.0]}, "finite and > 0"),
    ("FTO", {"K1": float("nan")}, "finite"),
    ("FTO", {"K2": [1.0, 2.0, 3.0]}, "1 or 2 values"),
    ("NDOB", {"L": 4.0}, "unknown parameter"),
    ("STA", {"S1": "fast"}, "numeric"),
])
def test_bad_parameters_raise_clear_errors(name: str, params: dict[str, object], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        make_observer(name, 2, **params)


def test_time_must_increase_in_a_stream() -> None:
    stream = ReferenceStream(make_observer("GMO", 1))
    row = ObserverTerms(np.array(0.0), p=np.zeros(1), tau_p=np.zeros(1))
    stream.step(row)
    with pytest.raises(ParameterError, match="time must increase"):
        stream.step(row)


def test_singular_mass_matrix_is_a_clear_error() -> None:
    """A joint that moves no mass makes M singular: the velocity family says so instead of a LinAlgError."""
    from fto_fmi.observers.terms import terms_from_arrays

    class Massless:
        n = 2
        joint_names = ("a", "b")

        def mass_matrix(self, q: np.ndarray) -> np.ndarray:
            m = np.zeros(q.shape[:-1] + (2, 2))
            m[..., 0, 0] = 1.0
            return m

        def tau_a(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
            return tau

    z = np.zeros((3, 2))
    with pytest.raises(ParameterError, match=r"mass matrix is singular \(first at t=0.001000 s\)"):
        terms_from_arrays(Massless(), np.arange(1, 4) * 1e-3, z, z, z, {"velocity"})  # type: ignore[arg-type]


@pytest.mark.parametrize("backend", ["reference", "core"])
def test_divergence_is_an_error_and_leaves_the_state_usable(backend: str, paper_run: SimRun) -> None:
    """GMO with K = 5000 at 1 ms (hK = 5) blows up: both backends say so, and after a reset the same stream
    estimates again like a fresh one."""
    import warnings

    from fto_fmi.errors import CoreError
    from fto_fmi.pipeline import make_stream

    terms = compute_terms(paper_scenario().robot(), paper_run.samples, {"momentum"})
    stream = make_stream(make_observer("GMO", 2, K=5000.0), None, backend)  # type: ignore[arg-type]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(CoreError, match="diverged"):
            stream.run(terms)
    stream.reset()
    fresh = make_stream(make_observer("GMO", 2, K=5000.0), None, backend)  # type: ignore[arg-type]
    part = terms.slice(slice(0, 50))
    again = stream.run(part)
    assert np.isfinite(again).all() and np.array_equal(again, fresh.run(part))
