"""One C call per sample: the robot terms and every observer's stream step (``fmu/src/fto_live.c``).

:class:`SampleStep` is the per-sample path of :class:`~fto_fmi.pipeline.StreamingEstimator` on the compiled
core: the sample goes into a fixed input buffer, one ctypes call computes the terms the observers need
(the planar arm's ``fto_arm_terms`` or a tree robot's ``fto_rbd_terms``) and steps every observer's C state
(the :class:`~fto_fmi.core.Stream` objects keep owning them: ``reset()`` and ``get_state()`` work as
before), and the estimates land in a fixed output buffer. No ctypes object is made per call.

Two entry points reach that one C step: :meth:`SampleStep.step_rows` goes through the CPython-API module
``fto_fmi._fto_step`` (``fmu/src/python/fto_step.c``: the sample's q, q̇, τ arrays are read in place through
the buffer protocol, no copy, no ctypes conversion), :meth:`SampleStep.step` through ctypes on the fixed
input buffer :attr:`SampleStep.x`. Both run ``fto_live_step3`` on the same context, bit for bit the same;
the first is used wherever the module was built (:func:`fast_step_type`; it needs Python's headers at
install).

:func:`arm_observer_terms` is the planar arm's batch twin (``fto_arm_series``, one C call for N samples):
with it ``analyze`` and the listener compute the 2-link arm's terms with the same C code, bit for bit, as
the FtoObserver FMU does.

Units: t s; q rad, q̇ rad/s, τ N·m (a tree robot: the log's effort, scaled by its effort gain); estimates
N·m.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_void_p
from functools import lru_cache
from typing import Any

import numpy as np

from . import core
from .errors import CoreError, ParameterError, SampleError
from .observers.terms import ObserverTerms

#: Most observers one SampleStep drives (FTO_LIVE_MAX_OBSERVERS).
MAX_OBSERVERS = 8


@lru_cache(maxsize=1)
def fast_step_type() -> Any:
    """The CPython-API step (``fto_fmi._fto_step.LiveStep``), or None where the module was not built
    (loaded on first use). A module older than its C sources (a source checkout not reinstalled) is a
    CoreError, as for the core."""
    try:
        from . import _fto_step  # type: ignore[attr-defined]
    except ImportError:
        return None
    from pathlib import Path

    path = Path(_fto_step.__file__)
    core._check_fresh(path)
    glue = Path(__file__).resolve().parents[1] / "fmu" / "src" / "python" / "fto_step.c"
    if glue.is_file() and glue.stat().st_mtime > path.stat().st_mtime:
        raise CoreError(f"the compiled step {path.name} is older than fmu/src/python/fto_step.c; rebuild it with "
                        "`.venv/bin/pip install -e .`")
    return _fto_step.LiveStep

_dp = POINTER(c_double)
_declared = False


def _lib() -> ctypes.CDLL:
    global _declared
    lib = core._lib()
    if not _declared:
        lib.fto_live_size.restype = c_size_t
        lib.fto_live_size.argtypes = []
        lib.fto_live_init.restype = c_int
        lib.fto_live_init.argtypes = [c_void_p, c_void_p, c_void_p, c_char_p, c_size_t]
        lib.fto_live_add.restype = c_int
        lib.fto_live_add.argtypes = [c_void_p, c_void_p, c_char_p, c_size_t]
        lib.fto_live_bind.restype = c_int
        lib.fto_live_bind.argtypes = [c_void_p, c_void_p, c_void_p, c_char_p, c_size_t]
        lib.fto_live_failed.restype = c_int
        lib.fto_live_failed.argtypes = [c_void_p]
        lib.fto_arm_check.restype = c_int
        lib.fto_arm_check.argtypes = [c_void_p, c_char_p, c_size_t]
        lib.fto_arm_series.restype = c_int
        lib.fto_arm_series.argtypes = [c_void_p, c_size_t, _dp, _dp, _dp, _dp, _dp, _dp, _dp, _dp,
                                       POINTER(c_size_t), c_char_p, c_size_t]
        _declared = True
    return lib


def c_terms_of(robot: Any) -> tuple[str, Any] | None:
    """("arm", fto_arm_params) for the planar 2-link arm, ("robot", fto_robot) for a robot on the C rigid-body
    terms, None for a robot the C core cannot evaluate (its terms then come from Python)."""
    own = getattr(robot, "c_terms", None)
    if own is not None:
        return own()  # type: ignore[no-any-return]
    struct = getattr(getattr(robot, "_c", None), "_r", None)
    return None if struct is None else ("robot", struct)


def arm_target(params: Any, friction: Any) -> tuple[str, Any] | None:
    """("arm", the C arm's parameters) of a planar arm's parameters and friction, None if the C arm refuses
    them (fto_arm_check)."""
    arm = core._arm_params(params, friction)
    msg = ctypes.create_string_buffer(core.MSG_LEN)
    lib = _lib()
    return ("arm", arm) if lib.fto_arm_check(ctypes.addressof(arm), msg, core.MSG_LEN) == 0 else None


class SampleStep:
    """Terms + every observer of one sample in one C call (see the module docstring).

    ``target``: what :func:`c_terms_of` returns; ``streams``: the observers' core Streams (at most
    :data:`MAX_OBSERVERS`, all for the robot's ``n`` joints); ``use_fast``: False keeps to ctypes (the
    benchmark's old path)."""

    def __init__(self, target: tuple[str, Any], streams: Sequence[core.Stream], n: int, *,
                 use_fast: bool = True) -> None:
        lib = _lib()
        if not 1 <= len(streams) <= MAX_OBSERVERS:
            raise ParameterError(f"one live step drives 1 … {MAX_OBSERVERS} observers, got {len(streams)}")
        kind, struct = target
        self._target = struct  # keeps the C robot alive as long as this step points at it
        self._streams = list(streams)
        self.n = int(n)
        self._ctx = ctypes.create_string_buffer(int(lib.fto_live_size()))
        self._msg = ctypes.create_string_buffer(core.MSG_LEN)
        addr = ctypes.addressof(struct)
        rc = lib.fto_live_init(self._ctx, addr if kind == "robot" else None, addr if kind == "arm" else None,
                               self._msg, core.MSG_LEN)
        if rc != 0:
            raise CoreError(self._msg.value.decode("utf-8", "replace"))
        for s in self._streams:
            if lib.fto_live_add(self._ctx, ctypes.addressof(s._state), self._msg, core.MSG_LEN) != 0:
                raise CoreError(self._msg.value.decode("utf-8", "replace"))
        #: the sample's input rows q, q̇, τ [3, n] and the estimates [observers, n], fixed buffers
        self.x = np.zeros((3, self.n))
        # (on a bytearray: an array that does not own its memory cannot be resized, the C step keeps writing here)
        self.out = np.frombuffer(bytearray(8 * len(self._streams) * self.n), dtype=np.float64).reshape(
            len(self._streams), self.n)
        if lib.fto_live_bind(self._ctx, self.x.ctypes.data, self.out.ctypes.data, self._msg, core.MSG_LEN) != 0:
            raise CoreError(self._msg.value.decode("utf-8", "replace"))
        proto = ctypes.CFUNCTYPE(c_int, c_void_p, c_double)
        self._fn = proto(("fto_live_run", lib))
        self._ctx_addr = ctypes.addressof(self._ctx)
        self._lib = lib
        self._live = None
        #: the CPython-API step ``fast(t, q, qd, tau) -> status`` on this context (None: not built)
        self.fast: Any = None
        live_step = fast_step_type() if use_fast else None
        if live_step is not None:
            if int(lib.fto_live_size()) != len(self._ctx):
                raise CoreError("the compiled step and the core library disagree on fto_live's size; reinstall")
            # keep: what the context points at (the robot's tables, the observers' C states) lives as long as
            # the step, even when only the bound ``fast`` is kept
            self._live = live_step(self._ctx, self.out, self._msg, (struct, [s._state for s in self._streams]))
            self.fast = self._live.step

    def step(self, t: float) -> None:
        """Step on the sample in :attr:`x` at time ``t`` (s); the estimates are then in :attr:`out`.
        A sample that is not finite is a SampleError, terms that cannot be computed a ParameterError, an
        observer that fails (diverged, time not increasing) a CoreError naming it."""
        if self._fn(self._ctx_addr, t) != 0:  # (ctypes converts t to a C double: a float or any real number)
            self._fail(float(t))

    def step_rows(self, t: float, q: Any, qd: Any, tau: Any) -> None:
        """Step on the sample q (rad), q̇ (rad/s), τ (N·m) at time ``t`` (s) through the CPython-API module,
        reading the three arrays in place (each C-contiguous float64 of ``n`` values, else TypeError /
        ValueError naming it); the estimates are then in :attr:`out`. Errors as :meth:`step`. Only where
        :attr:`fast` is set (the module was built)."""
        if self.fast is None:
            raise CoreError("the compiled step fto_fmi._fto_step is not built (Python's headers were missing at "
                            "install); use step()")
        if self.fast(t, q, qd, tau) != 0:
            self._fail(float(t), (q, qd, tau))

    def _fail(self, t: float, rows: tuple[Any, Any, Any] | None = None) -> None:
        where = int(self._lib.fto_live_failed(self._ctx))
        text = self._msg.value.decode("utf-8", "replace")
        if where == -2:
            shown = self.x.tolist() if rows is None else [np.asarray(r).tolist() for r in rows]
            raise SampleError(f"sample at t={t} s: need finite q, qd, tau of {self.n} joints each, got "
                              f"{shown} ({text})")
        if where == -1:
            raise ParameterError(f"sample at t={t} s: {text}")
        raise CoreError(f"{self._streams[where].observer.name}: {text}")


def arm_observer_terms(arm: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                       families: Sequence[str]) -> ObserverTerms:
    """The planar arm's observer terms of N samples ([N, 2] arrays) in one C call (``fto_arm_series``)."""
    lib = _lib()
    qa, qda, ta = (np.ascontiguousarray(a, dtype=np.float64) for a in (q, qd, tau))
    if not (qa.shape == qda.shape == ta.shape and qa.ndim == 2 and qa.shape[1] == 2):
        raise ParameterError(f"planar arm terms: q, qd, tau must be [N, 2], got {qa.shape}, {qda.shape}, "
                             f"{ta.shape}")
    N = qa.shape[0]
    mom, vel = "momentum" in families, "velocity" in families
    vec = {k: np.empty((N, 2)) for k in (("p", "tau_p") if mom else ()) + (("tau_a",) if vel else ())}
    mat = {k: np.empty((N, 2, 2)) for k in (("M", "Minv") if vel else ())}
    done = c_size_t(0)
    msg = ctypes.create_string_buffer(core.MSG_LEN)

    def ptr(a: np.ndarray | None) -> Any:
        return None if a is None else a.ctypes.data_as(_dp)

    rc = lib.fto_arm_series(ctypes.addressof(arm), N, ptr(qa), ptr(qda), ptr(ta), ptr(vec.get("p")),
                            ptr(vec.get("tau_p")), ptr(vec.get("tau_a")), ptr(mat.get("M")), ptr(mat.get("Minv")),
                            byref(done), msg, core.MSG_LEN)
    if rc != 0:
        k = done.value
        raise ParameterError(f"sample {k} (t={float(np.asarray(t)[k]):.6f} s): "
                             f"{msg.value.decode('utf-8', 'replace')}")
    fields: dict[str, np.ndarray] = {**vec, **mat}
    if vel:
        fields.update(q=qa, qd=qda)
    return ObserverTerms(np.asarray(t, dtype=float), **fields)
