"""The compiled C observer core against the NumPy reference, and its own identities and error handling."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from functools import cache

import numpy as np
import pytest
from terms_support import random_terms

from fto_fmi import core
from fto_fmi.errors import CoreError, ParameterError
from fto_fmi.observers import OBSERVERS, ObserverTerms, compute_terms, make_observer, run_reference
from fto_fmi.pipeline import estimate
from fto_fmi.robots.base import Friction
from fto_fmi.robots.planar2 import Planar2Link
from fto_fmi.sim import SimRun, paper_scenario

TOL = 1e-9  # N·m; the two implementations differ by rounding only (observed ~1e-12)


@pytest.fixture(scope="module")
def terms(paper_run: SimRun) -> ObserverTerms:
    return compute_terms(paper_scenario().robot(), paper_run.samples)


@pytest.fixture(scope="module")
def friction_terms(paper_run: SimRun) -> ObserverTerms:
    robot = Planar2Link(friction=Friction.of(2, fc=[0.3, 0.2], fv=[0.1, 0.05]))
    return compute_terms(robot, paper_run.samples)


@pytest.fixture(scope="module")
def paper_reference(terms: ObserverTerms) -> Callable[[str, float | None], np.ndarray]:
    """``run_reference`` of an observer with the paper gains over the module's ``terms``, once per (name,
    max_step): the agreement tests and the bit-for-bit tests below ask for some of the same runs."""
    @cache
    def reference(name: str, max_step: float | None) -> np.ndarray:
        out = run_reference(make_observer(name, 2), terms, max_step)
        out.setflags(write=False)
        return out
    return reference


def max_diff(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b)))


# ---------------------------------------------------------------------- agreement with the reference
@pytest.mark.parametrize("max_step", [None, 2.5e-4, 3e-4])
@pytest.mark.parametrize("name", list(OBSERVERS))
def test_core_matches_reference(name: str, max_step: float | None, terms: ObserverTerms,
                                paper_reference: Callable[[str, float | None], np.ndarray]) -> None:
    obs = make_observer(name, 2)
    ref = paper_reference(name, max_step)
    out = core.run(obs, terms, max_step)
    assert np.isfinite(out).all()
    assert max_diff(out, ref) <= TOL
    assert np.abs(ref).max() > 1.0  # the estimates are not trivially zero


# Lower exponents (2α−1 or 3α−2 below ~0.4, e.g. FTO_basic at α <= 0.8) make the Euler-discretised observer
# chatter chaotically at the sample scale: last-bit differences between numpy's SIMD pow / BLAS matmul and
# libm (and the core's one-pow chain for 2α−1, 3α−2) then grow to macroscopic size, for any two
# implementations; there the core is only checked for its identities (stream = batch, ESO = FTO(1)).
@pytest.mark.parametrize(("name", "alpha"), [
    ("FTO", 0.55), ("FTO", 0.75), ("FTO", 1.0), ("FTO_reduced", 0.6), ("FTO_reduced", 0.75),
    ("FTO_basic", 0.85), ("FTO_basic", 0.9), ("FTO_basic", 0.95),
])
def test_alpha_variants_match_reference(name: str, alpha: float, terms: ObserverTerms) -> None:
    obs = make_observer(name, 2, alpha=alpha)
    assert max_diff(core.run(obs, terms), run_reference(obs, terms)) <= TOL


@pytest.mark.parametrize("name", ["GMO", "ESO", "STA"])
def test_pow_free_observers_equal_the_reference_bit_for_bit(
        name: str, paper_run_noiseless: SimRun, terms: ObserverTerms,
        paper_reference: Callable[[str, float | None], np.ndarray]) -> None:
    """GMO, ESO (exponent 1) and STA (square root) use no pow(): the same equations in the same order of
    operations give the same bits, noisy or not, with sub-steps or not."""
    clean = compute_terms(paper_scenario().robot(), paper_run_noiseless.samples, ["momentum"])
    obs = make_observer(name, 2)
    for x in (clean, terms):
        for max_step in (None, 4e-4):
            ref = paper_reference(name, max_step) if x is terms else run_reference(obs, x, max_step)
            assert np.array_equal(core.run(obs, x, max_step), ref)


@pytest.mark.parametrize("n", [1, 3, 7, core.MAX_JOINTS])
def test_n_joints_match_reference(n: int) -> None:
    x = random_terms(n, 400, seed=n)
    for name in OBSERVERS:
        obs = make_observer(name, n)
        assert max_diff(core.run(obs, x, 5e-4), run_reference(obs, x, 5e-4)) <= TOL, name


def test_pipeline_core_backend_matches_reference(paper_run: SimRun) -> None:
    robot = paper_scenario().robot()
    observers = [make_observer(name, 2) for name in OBSERVERS]
    fast = estimate(paper_run.samples, robot, observers, backend="core", chunk=1000)
    slow = estimate(paper_run.samples, robot, observers, backend="reference", chunk=1000)
    for name in OBSERVERS:
        assert max_diff(fast.tau_ext[name], slow.tau_ext[name]) <= TOL
        assert fast.metrics[name]["rmse"] == pytest.approx(slow.metrics[name]["rmse"], rel=1e-9)


# ---------------------------------------------------------------------- identities of the core
@pytest.mark.parametrize("name", list(OBSERVERS))
def test_stream_steps_equal_batch_bit_for_bit(name: str, terms: ObserverTerms) -> None:
    obs = make_observer(name, 2)
    part = terms.slice(slice(0, 1500))
    batch = core.Stream(obs, 3e-4).run(part)
    stream = core.Stream(obs, 3e-4)
    steps = np.array([stream.step(part.row(k)) for k in range(len(part))])
    assert np.array_equal(steps, batch)


@pytest.mark.parametrize("name", list(OBSERVERS))
def test_chunked_batch_equals_one_shot(name: str, terms: ObserverTerms) -> None:
    obs = make_observer(name, 2)
    whole = core.run(obs, terms)
    stream = core.Stream(obs)
    bounds = [0, 1, 2, 700, 701, 2500, len(terms)]
    parts = [stream.run(terms.slice(slice(a, b))) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    parts.append(stream.run(terms.slice(slice(len(terms), len(terms)))))  # empty block: no-op
    assert np.array_equal(np.concatenate(parts), whole)


def test_mixed_step_and_batch_continue_one_state(terms: ObserverTerms) -> None:
    obs = make_observer("FTO", 2)
    whole = core.run(obs, terms.slice(slice(0, 300)))
    stream = core.Stream(obs)
    a = stream.run(terms.slice(slice(0, 100)))
    b = np.array([stream.step(terms.row(k)) for k in range(100, 200)])
    c = stream.run(terms.slice(slice(200, 300)))
    assert np.array_equal(np.concatenate([a, b, c]), whole)


def test_reset_reinitialises(terms: ObserverTerms) -> None:
    obs = make_observer("FTO", 2)
    stream = core.Stream(obs)
    first = stream.run(terms.slice(slice(0, 1200)))
    later = terms.slice(slice(2000, 3200))
    stream.reset()
    assert np.array_equal(stream.run(later), core.run(obs, later))
    stream.reset()
    assert np.array_equal(stream.run(terms.slice(slice(0, 1200))), first)


def test_eso_is_fto_with_alpha_one_bit_identical(terms: ObserverTerms) -> None:
    eso = core.run(make_observer("ESO", 2), terms, 3e-4)
    fto1 = core.run(make_observer("FTO", 2, alpha=1.0), terms, 3e-4)
    assert np.array_equal(eso, fto1)
    assert not np.array_equal(eso, core.run(make_observer("FTO", 2, alpha=0.9), terms, 3e-4))


def test_signed_power() -> None:
    rng = np.random.default_rng(0)
    for x in np.concatenate([rng.standard_normal(200) * 10, [0.0, -0.0, 1e-300, -1e300]]):
        assert core.spow(x, 1.0) == x
        assert core.spow(x, 0.5) == math.copysign(math.sqrt(abs(x)), x) or x == 0
        assert core.spow(x, 0.9) == pytest.approx(math.copysign(abs(x) ** 0.9, x), rel=1e-15)
    assert core.spow(0.0, 0.8) == 0.0
    assert core.spow(-2.0, 0.0) == -1.0
    assert math.isnan(core.spow(float("nan"), 0.9))


@pytest.mark.parametrize("name", list(OBSERVERS))
def test_fmu_style_stepping_equals_stream(name: str, terms: ObserverTerms) -> None:
    obs = make_observer(name, 2)
    part = terms.slice(slice(0, 400))
    expected = core.Stream(obs, 3e-4).run(part)
    s = core.Stream(obs, 3e-4)
    s.start(part.row(0))
    got = [s.estimate(part.row(0))]
    for k in range(1, len(part)):
        s.advance(part.row(k - 1), float(part.t[k] - part.t[k - 1]))
        got.append(s.estimate(part.row(k)))
    assert np.array_equal(np.array(got), expected)


def test_state_round_trip(terms: ObserverTerms) -> None:
    obs = make_observer("FTO_basic", 2)
    s = core.Stream(obs)
    s.run(terms.slice(slice(0, 1000)))
    saved = s.get_state()
    assert len(saved) == core.state_size()
    a = s.run(terms.slice(slice(1000, 2000)))
    s.set_state(saved)
    b = s.run(terms.slice(slice(1000, 2000)))
    assert np.array_equal(a, b)
    other = core.Stream(make_observer("FTO_basic", 2, alpha=0.8))
    with pytest.raises(CoreError, match="other parameters"):
        other.set_state(saved)
    with pytest.raises(CoreError, match="bytes"):
        s.set_state(saved[:-8])


def test_kinds_match_reference_classes() -> None:
    info = core.kinds()
    assert [k.name for k in info] == list(OBSERVERS)
    for k in info:
        cls = OBSERVERS[k.name]
        assert k.family == cls.family
        assert k.n_states == len(cls.state_names)
        assert k.gains == {key: spec.default for key, spec in cls.gains.items()}
        if cls.alpha_range is None:
            assert k.alpha_low is None and k.alpha_default == 1.0
        else:
            assert k.alpha_low == cls.alpha_range[0]
            assert k.alpha_default == cls.alpha_default


# ---------------------------------------------------------------------- errors
def test_c_rejects_alpha_out_of_range(terms: ObserverTerms) -> None:
    with pytest.raises(ParameterError, match="alpha"):
        make_observer("FTO", 2, alpha=1.2)  # the reference validates first
    for name, bad, text in (("FTO", 0.5, "0.5 < alpha <= 1"), ("FTO", 1.01, "0.5 < alpha"),
                            ("FTO_basic", 0.66, "0.6667 < alpha <= 1"), ("FTO_reduced", math.nan, "alpha")):
        obs = make_observer(name, 2)
        obs.alpha = bad  # bypass the Python check: the C core is the second line of defence
        with pytest.raises(CoreError, match=text):
            core.Stream(obs)


def test_c_rejects_bad_gains() -> None:
    obs = make_observer("FTO", 2)
    obs.params["K2"] = np.array([1e4, -1.0])
    with pytest.raises(CoreError, match="gain K2 of joint 2 must be finite and > 0, got -1"):
        core.Stream(obs)
    obs = make_observer("STA", 2)
    obs.params["S1"] = np.array([np.inf, 1.0])
    with pytest.raises(CoreError, match="gain S1 of joint 1"):
        core.Stream(obs)
    obs = make_observer("GMO", 2)
    obs.params["K"] = np.ones(3)
    with pytest.raises(CoreError, match="gain K has 3 values for 2 joints"):
        core.Stream(obs)
    with pytest.raises(ParameterError, match="needs 1 or 2 values"):
        make_observer("GMO", 2, K=[1.0, 2.0, 3.0])


def test_too_many_joints() -> None:
    with pytest.raises(CoreError, match=f"1..{core.MAX_JOINTS} joints"):
        core.Stream(make_observer("FTO", core.MAX_JOINTS + 1))


def test_bad_max_step() -> None:
    with pytest.raises(ParameterError, match="max_step"):
        core.Stream(make_observer("FTO", 2), -1e-3)
    x = random_terms(2, 3, seed=1)
    with pytest.raises(CoreError, match="raise max_step"):
        core.run(make_observer("FTO", 2), x, 1e-12)


@pytest.mark.parametrize(("name", "field"), [("FTO", "p"), ("GMO", "tau_p"), ("FTO_reduced", "M"),
                                             ("NDOB", "qd"), ("FTO_basic", "q")])
def test_nan_input_is_an_error(name: str, field: str, terms: ObserverTerms) -> None:
    part = terms.slice(slice(0, 200))
    bad = getattr(part, field).copy()
    bad[123].flat[0] = np.nan
    fields = {f: getattr(part, f) for f in ("p", "tau_p", "q", "qd", "tau_a", "M", "Minv")}
    fields[field] = bad
    broken = ObserverTerms(part.t, **fields)
    stream = core.Stream(make_observer(name, 2))
    with pytest.raises(CoreError, match=rf"sample 123: {field}\[0\] is not finite"):
        stream.run(broken)
    # the 123 good samples were consumed: the state continues from them, not from garbage
    rest = stream.run(part.slice(slice(123, 200)))
    assert np.array_equal(rest, core.run(make_observer(name, 2), part)[123:])


def test_time_must_increase(terms: ObserverTerms) -> None:
    part = terms.slice(slice(0, 50))
    t = part.t.copy()
    t[20] = t[19]
    fields = {f: getattr(part, f) for f in ("p", "tau_p", "q", "qd", "tau_a", "M", "Minv")}
    with pytest.raises(CoreError, match="sample 20: time step h = 0 s must be finite and > 0"):
        core.run(make_observer("FTO", 2), ObserverTerms(t, **fields))
    t[20] = np.inf
    with pytest.raises(CoreError, match="sample 20: time t = inf is not finite"):
        core.run(make_observer("FTO", 2), ObserverTerms(t, **fields))


def test_missing_family_and_wrong_shape(terms: ObserverTerms) -> None:
    momentum_only = ObserverTerms(terms.t, terms.p, terms.tau_p)
    with pytest.raises(CoreError, match="needs the velocity terms"):
        core.run(make_observer("NDOB", 2), momentum_only)
    with pytest.raises(CoreError, match=r"term p has shape \(4001, 2\), expected \(4001, 3\)"):
        core.run(make_observer("FTO", 3), momentum_only)


def test_divergence_is_an_error() -> None:
    x = random_terms(2, 400, seed=2)
    with pytest.raises(CoreError, match="diverged"):
        core.run(make_observer("GMO", 2, K=1e5), x)


def test_fmu_style_errors(terms: ObserverTerms) -> None:
    s = core.Stream(make_observer("FTO", 2))
    with pytest.raises(CoreError, match="advance before start"):
        s.advance(terms.row(0), 1e-3)
    with pytest.raises(CoreError, match="estimate before start"):
        s.estimate()
    s.start(terms.row(0))
    with pytest.raises(CoreError, match="h = -0.001 s"):
        s.advance(terms.row(0), -1e-3)
    g = core.Stream(make_observer("GMO", 2))
    g.start(terms.row(0))
    with pytest.raises(CoreError, match="needs the term p"):
        g.estimate()


def test_states_view(terms: ObserverTerms) -> None:
    s = core.Stream(make_observer("FTO", 2))
    assert not s.started
    out = s.run(terms.slice(slice(0, 500)))
    z = s.states()
    assert s.started and s.samples_seen == 500 and z.shape == (2, 2)
    # after sample 499 the state is that before the update at t[499]: z₂ is the estimate, z₁ tracks p
    assert np.array_equal(z[1], out[-1])
    assert np.abs(z[0] - terms.p[499]).max() < 0.1 * np.abs(terms.p[499]).max()


def test_per_step_time_is_reported(terms: ObserverTerms) -> None:
    us = core.per_step_us(make_observer("FTO", 2), terms.slice(slice(0, 2000)), repeat=2)
    assert math.isfinite(us) and us > 0
    with pytest.raises(ParameterError, match="needs samples"):
        core.per_step_us(make_observer("FTO", 2), terms.slice(slice(0, 0)))


def test_stale_library_is_refused(tmp_path) -> None:  # noqa: ANN001
    import os

    lib, src = tmp_path / "_fto_core.so", tmp_path / "src"
    src.mkdir()
    lib.write_bytes(b"")
    (src / "fto_core.c").write_text("/* */")
    os.utime(lib, (1_000_000, 1_000_000))
    with pytest.raises(CoreError, match=r"older than fmu/src/fto_core.c; rebuild it"):
        core._check_fresh(lib, src)
    os.utime(lib, None)
    os.utime(src / "fto_core.c", (1_000_000, 1_000_000))
    core._check_fresh(lib, src)  # fresh: no error


# ---------------------------------------------------------------------- the C sources on their own
SANITIZER_DRIVER = r"""
#include "fto_core.h"
#include "fto_arm.h"
#include <math.h>
#include <stdio.h>
#include <string.h>
#define N 200
#define NJ FTO_MAX_JOINTS
static double t[N], p[N * NJ], tp[N * NJ], q[N * NJ], qd[N * NJ], ta[N * NJ], M[N * NJ * NJ], Mi[N * NJ * NJ];
static double out_run[N * NJ], out_step[N * NJ];
int main(void) {
    char tiny[6], msg[FTO_MSG_LEN];
    fto_params par;
    fto_state s, s2;
    fto_series sr = {p, tp, q, qd, ta, M, Mi};
    size_t done, k;
    int kind, i, j, bad = 0;
    for (k = 0; k < N; ++k) t[k] = 1e-3 * (double)k + 1e-5 * sin((double)k);
    for (k = 0; k < N * NJ; ++k) {
        p[k] = q[k] = sin(0.01 * k);
        tp[k] = qd[k] = cos(0.02 * k);
        ta[k] = p[k] * 3;
    }
    for (k = 0; k < N; ++k) for (i = 0; i < NJ; ++i) for (j = 0; j < NJ; ++j)
        M[(k * NJ + i) * NJ + j] = Mi[(k * NJ + i) * NJ + j] = (i == j) ? 1.0 + 0.1 * i : 0.01;
    for (kind = 0; kind < FTO_N_KINDS; ++kind) {
        if (fto_params_default(&par, kind, NJ, msg, sizeof msg)) return 10;
        par.max_step = 3e-4;
        if (fto_init(&s, &par, msg, sizeof msg) || fto_init(&s2, &par, msg, sizeof msg)) return 11;
        if (fto_run(&s, N, t, &sr, out_run, &done, msg, sizeof msg) || done != N) { puts(msg); return 12; }
        for (k = 0; k < N; ++k) {
            const size_t v = k * NJ, m = k * NJ * NJ;
            fto_terms x = {p + v, tp + v, q + v, qd + v, ta + v, M + m, Mi + m};
            if (fto_stream_step(&s2, t[k], &x, out_step + k * NJ, tiny, sizeof tiny)) return 13;
        }
        if (memcmp(out_run, out_step, sizeof out_run) != 0) {
            printf("%s: stream != batch\n", fto_kind_name(kind));
            bad = 1;
        }
    }
    par.alpha = 3.0; par.kind = FTO_FTO;
    if (fto_init(&s, &par, tiny, sizeof tiny) != FTO_ERR_PARAM || strlen(tiny) != sizeof tiny - 1) return 20;
    if (fto_init(&s, &par, NULL, 0) != FTO_ERR_PARAM) return 21;
    if (fto_init(NULL, &par, msg, sizeof msg) != FTO_ERR_NULL) return 22;
    if (fto_init(&s, NULL, msg, sizeof msg) != FTO_ERR_NULL) return 22;
    par.alpha = 0.9; par.n = NJ + 1;
    if (fto_init(&s, &par, msg, sizeof msg) != FTO_ERR_PARAM) return 23;
    par.n = 2;
    if (fto_init(&s, &par, msg, sizeof msg)) return 24;
    if (fto_run(NULL, 3, t, &sr, out_run, NULL, msg, sizeof msg) != FTO_ERR_NULL) return 25;
    if (fto_run(&s, 3, NULL, &sr, out_run, NULL, msg, sizeof msg) != FTO_ERR_NULL) return 26;
    if (fto_estimate(&s, NULL, out_run, msg, sizeof msg) != FTO_ERR_STATE) return 27;
    if (fto_advance(&s, NULL, 1e-3, msg, sizeof msg) != FTO_ERR_STATE) return 28;
    p[3] = NAN;
    if (fto_run(&s, N, t, &sr, out_run, &done, msg, sizeof msg) != FTO_ERR_INPUT || done != 1) return 29;
    p[3] = INFINITY;
    {
        fto_terms x = {p + 2, tp, NULL, NULL, NULL, NULL, NULL};
        if (fto_stream_step(&s, 1.0, &x, out_run, msg, sizeof msg) != FTO_ERR_INPUT) return 30;
    }
    {
        fto_plant pl;
        fto_plant_params pp;
        fto_plant_params_paper(&pp);
        if (fto_plant_init(&pl, &pp, msg, sizeof msg)) return 40;
        for (k = 0; k < 500; ++k) if (fto_plant_advance(&pl, msg, sizeof msg)) return 41;
        pp.dt = -1.0;
        if (fto_plant_init(&pl, &pp, tiny, sizeof tiny) != FTO_ERR_PARAM) return 42;
        if (fto_plant_init(NULL, &pp, NULL, 0) != FTO_ERR_NULL) return 43;
    }
    if (!bad) puts("ok");
    return bad;
}
"""


def test_c_sources_under_sanitizers(tmp_path) -> None:  # noqa: ANN001
    """Build fto_core.c + fto_arm.c (+ fto_rng.c) with the strict warning set and ASan/UBSan, drive every kind at the
    largest n (batch == stream bit for bit, in C), the error paths and message truncation."""
    import shutil
    import subprocess
    from pathlib import Path

    # $CC: conftest's cc_cache shim when set, so the objects are reused across runs while their sources stay
    cc = shutil.which(os.environ.get("CC", "")) or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    from run_cache import built_once

    src = Path(__file__).resolve().parents[1] / "fmu" / "src"
    flags = ["-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-ffp-contract=off",
             "-fsanitize=address,undefined", "-fno-sanitize-recover=all", f"-I{src}"]

    def compile_driver(d: Path) -> None:
        driver = d / "driver.c"
        driver.write_text(SANITIZER_DRIVER)
        build = subprocess.run([cc, *flags, "-o", str(d / "driver"), str(driver), str(src / "fto_core.c"),
                                str(src / "fto_arm.c"), str(src / "fto_rng.c"), "-lm"],
                               capture_output=True, text=True, timeout=120)
        if build.returncode != 0 and "sanitize" in build.stderr and "cannot find" in build.stderr:
            pytest.skip("sanitizer runtime not installed")
        assert build.returncode == 0, build.stderr

    # compiled once while the sources, this driver, the flags and the compiler stay the same
    from cc_cache import REAL_ENV

    real_cc = os.environ.get(REAL_ENV, cc)  # the compiler behind the shim (whose path changes with every run)
    exe = built_once("asan-core-driver", [real_cc, *flags, SANITIZER_DRIVER], compile_driver) / "driver"
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120,
                         env={"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "print_stacktrace=1"})
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stdout + res.stderr


def test_stream_pickles_with_its_state(terms: ObserverTerms) -> None:
    import pickle

    s = core.Stream(make_observer("STA", 2), 4e-4)
    s.run(terms.slice(slice(0, 700)))
    clone = pickle.loads(pickle.dumps(s))
    nxt = terms.slice(slice(700, 1400))
    assert np.array_equal(clone.run(nxt), s.run(nxt))
