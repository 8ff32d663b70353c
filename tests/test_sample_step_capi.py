"""The per-sample step through the CPython API (``fto_fmi._fto_step``, ``fmu/src/python/fto_step.c``): built
wherever Python's headers are, bit-identical to the ctypes step on the same context, reads NumPy arrays in
place, refuses what it cannot read in place with an error naming the argument, and holds the buffers it
writes into for as long as it lives."""

from __future__ import annotations

import sysconfig
from pathlib import Path

import numpy as np
import pytest

from fto_fmi import sample_step
from fto_fmi.errors import SampleError
from fto_fmi.pipeline import StreamingEstimator, build_observers
from fto_fmi.robots.planar2 import Planar2Link

PERIOD = 1e-3
needs_capi = pytest.mark.skipif(sample_step.fast_step_type() is None, reason="fto_fmi._fto_step not built")


def test_the_capi_step_is_built_where_python_headers_exist() -> None:
    headers = Path(sysconfig.get_paths()["include"]) / "Python.h"
    if not headers.is_file():
        pytest.skip(f"no {headers}: the optional extension cannot be built here")
    assert sample_step.fast_step_type() is not None, "Python.h is there but fto_fmi._fto_step was not built"


def _panda():  # noqa: ANN202
    pytest.importorskip("pinocchio")
    from fto_fmi.robots.select import robot_from_args

    return robot_from_args("panda")


@needs_capi
@pytest.mark.parametrize("robot_name", ["planar2", "panda"])
def test_capi_step_equals_the_ctypes_step_bit_for_bit(robot_name: str) -> None:
    robot = Planar2Link() if robot_name == "planar2" else _panda()
    n = robot.n
    names = ["FTO", "GMO", "NDOB", "FTO_reduced", "STA"]
    new = StreamingEstimator(robot, build_observers(names, n))
    old = StreamingEstimator(robot, build_observers(names, n), fast_step=False)
    assert new._one is not None and new._one.fast is not None
    assert old._one is not None and old._one.fast is None
    rng = np.random.default_rng(7)
    for k in range(600):
        if k == 300:  # a reset in between re-initialises both the same way
            new.reset()
            old.reset()
        q, qd, tau = rng.normal(0, 0.4, (3, n))
        a, b = new.step(k * PERIOD, q, qd, tau), old.step(k * PERIOD, q, qd, tau)
        assert list(a) == names
        for name in names:
            assert np.array_equal(a[name], b[name]), (robot_name, name, k)
            assert a[name] is not b[name] and not np.shares_memory(a[name], new._one.out)  # copies out


@needs_capi
def test_capi_step_reads_the_arrays_in_place_and_writes_the_fixed_output() -> None:
    est = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2))
    one = est._one
    assert one is not None
    state = np.array([[0.1, 0.2], [0.0, 0.0], [1.0, -2.0]])
    one.step_rows(0.0, state[0], state[1], state[2])
    x_before = one.x.copy()
    one.step_rows(PERIOD, state[0], state[1], state[2])
    assert np.array_equal(one.x, x_before)  # the ctypes input buffer was not used: the rows were read in place
    ref = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2), fast_step=False)
    ref.step(0.0, *state)
    assert np.array_equal(ref.step(PERIOD, *state)["FTO"], one.out[0])
    readonly = state.copy()
    readonly.setflags(write=False)
    one.step_rows(2 * PERIOD, readonly[0], readonly[1], readonly[2])  # inputs need not be writable


@needs_capi
def test_capi_step_names_what_it_cannot_read() -> None:
    est = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2))
    one = est._one
    assert one is not None
    z = np.zeros(2)
    with pytest.raises(TypeError, match=r"^qd: need float64 values \(buffer format 'd'\), got format 'f'"):
        one.fast(0.0, z, np.zeros(2, dtype=np.float32), z)
    with pytest.raises(TypeError, match=r"^q: need float64 values .*got format 'q'|^q: need float64 .*'l'"):
        one.fast(0.0, np.zeros(2, dtype=np.int64), z, z)
    with pytest.raises(ValueError, match=r"^tau: need 2 values, got 3$"):
        one.fast(0.0, z, z, np.zeros(3))
    with pytest.raises(TypeError, match=r"^q: need a C-contiguous float64 buffer of 2 values, got a numpy.ndarray"):
        one.fast(0.0, np.zeros(4)[::2], z, z)
    with pytest.raises(TypeError, match=r"^q: need a C-contiguous float64 buffer of 2 values, got a list"):
        one.fast(0.0, [0.0, 0.0], z, z)
    with pytest.raises(TypeError, match=r"takes 4 arguments, got 3"):
        one.fast(0.0, z, z)
    with pytest.raises(TypeError):
        one.fast("now", z, z, z)
    # the estimator itself takes such samples through its copying path: the same numbers
    ref = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2), fast_step=False)
    for k, (q, qd, tau) in enumerate([([0.1, 0.2], [0.0, 0.0], [1.0, 2.0]),
                                      (np.array([0.1, 0.2], dtype=np.float32), z, np.ones(2)),
                                      (np.linspace(0, 1, 4)[::2], z, np.ones(2))]):
        assert np.array_equal(est.step(k * PERIOD, q, qd, tau)["FTO"], ref.step(k * PERIOD, q, qd, tau)["FTO"])


@needs_capi
def test_capi_step_reports_a_bad_sample_as_the_ctypes_step_does() -> None:
    msgs = []
    for fast in (True, False):
        est = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2), fast_step=fast)
        est.step(0.0, np.zeros(2), np.zeros(2), np.zeros(2))
        with pytest.raises(SampleError) as err:
            est.step(PERIOD, np.zeros(2), np.zeros(2), np.array([0.0, np.nan]))
        msgs.append(str(err.value))
    assert msgs[0] == msgs[1]
    assert "joint 2 tau is not finite" in msgs[0]


@needs_capi
def test_live_step_refuses_a_context_that_is_not_one() -> None:
    LiveStep = sample_step.fast_step_type()
    out, msg = np.zeros(2), bytearray(64)
    from fto_fmi import _fto_step  # type: ignore[attr-defined]

    size = _fto_step.CONTEXT_SIZE
    with pytest.raises(ValueError, match="is not an fto_live set up by fto_live_init"):
        LiveStep(bytearray(size), out, msg)  # zeros: never initialised
    with pytest.raises(ValueError, match=f"the context has 10 bytes, an fto_live has {size}"):
        LiveStep(bytearray(10), out, msg)
    with pytest.raises((TypeError, BufferError)):
        LiveStep(bytes(size), out, msg)  # read-only: the step writes into its context


@needs_capi
def test_live_step_holds_its_buffers_while_it_lives() -> None:
    est = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2))
    one = est._one
    assert one is not None
    with pytest.raises((ValueError, BufferError)):
        one.out.resize((4, 2), refcheck=False)  # exported to the step: NumPy may not reallocate it
    step, out = one.fast, one.out
    del est, one  # the bound step keeps its LiveStep, which keeps the context, the buffers, robot and states
    import gc

    gc.collect()
    ref = StreamingEstimator(Planar2Link(), build_observers(["FTO"], 2), fast_step=False)
    for k in range(3):
        assert step(k * PERIOD, np.full(2, 0.1), np.full(2, 0.2), np.ones(2)) == 0
        assert np.array_equal(out[0], ref.step(k * PERIOD, np.full(2, 0.1), np.full(2, 0.2), np.ones(2))["FTO"])
