"""Python face of the compiled C observer core (``fmu/src/fto_core.c``, the same source as the FMUs).

The core is compiled at ``pip install`` time into ``fto_fmi/_fto_core<EXT_SUFFIX>``, a plain shared library
loaded here with ctypes. Parameters come from a validated reference :class:`~fto_fmi.observers.Observer`
(``obs.name``, ``obs.params``, ``obs.alpha``), so validation lives in one place; the C checks are a second
line of defence and their messages surface as :class:`~fto_fmi.errors.CoreError`.

- :class:`Stream` — ``step(row)`` (one sample), ``run(terms)`` (a block, one C call), ``reset()``, and the
  FMU-style ``start(row)`` / ``advance(row, h)`` / ``estimate(row)``, ``get_state()`` / ``set_state()``.
- :func:`run` — τ̂_ext [N, n] (N·m) of one observer over a block of terms.
- :func:`simulate_arm_c` — the C TwoLinkArm plant (RK4, quintic, PID, disturbances, seeded noise) on a
  :class:`~fto_fmi.sim.Scenario`; :func:`arm_terms_c` — the C planar-arm terms of a record
  (:class:`ArmTerms`: of one sample at a time).

Semantics are those of :class:`~fto_fmi.observers.ReferenceStream` (see ``observers/discrete.py``).
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_ulonglong, c_void_p
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import layout
from .errors import CoreError, ParameterError
from .observers.base import SCHEMES, Observer
from .observers.discrete import check_max_step
from .observers.terms import ObserverTerms

if TYPE_CHECKING:
    from .robots.base import Friction
    from .robots.planar2 import Planar2Params
    from .sim.arm import SimRun
    from .sim.scenarios import Scenario

#: Largest number of joints the core handles (FTO_MAX_JOINTS in fto_core.h).
MAX_JOINTS = 16
MAX_STATES = 3
MAX_GAINS = 4
MSG_LEN = 512
ARM_MAX_PROFILES = 8

_STATUS = {0: "ok", 1: "null pointer", 2: "parameter", 3: "input", 4: "time", 5: "state", 6: "diverged"}


@layout.mirrors("fto_params")
class _Params(ctypes.Structure):
    _fields_ = [("kind", c_int), ("n", c_int), ("alpha", c_double),
                ("gain", (c_double * MAX_JOINTS) * MAX_GAINS), ("max_step", c_double), ("scheme", c_int)]


@layout.mirrors("fto_series")
@layout.mirrors("fto_terms")
class _Views(ctypes.Structure):
    """fto_terms and fto_series share this layout: seven pointers p, tau_p, q, qd, tau_a, M, Minv."""

    _fields_ = [(name, c_void_p) for name in ("p", "tau_p", "q", "qd", "tau_a", "M", "Minv")]


@layout.mirrors("fto_terms_buf")
class _TermsBuf(ctypes.Structure):
    _fields_ = [(name, c_double * MAX_JOINTS) for name in ("p", "tau_p", "q", "qd", "tau_a")] + [
        (name, c_double * (MAX_JOINTS * MAX_JOINTS)) for name in ("M", "Minv")]


@layout.mirrors("fto_state")
class _State(ctypes.Structure):
    """fto_state of fto_core.h (checked field by field against the library's layout table at load time)."""

    _fields_ = [("par", _Params), ("n_states", c_int), ("expo", c_double * MAX_STATES),
                ("started", c_int), ("has_held", c_int), ("t_last", c_double), ("n_samples", c_ulonglong),
                ("z", (c_double * MAX_JOINTS) * MAX_STATES), ("held", _TermsBuf)]


@layout.mirrors("fto_arm_params")
class _ArmParams(ctypes.Structure):
    _fields_ = [("l1", c_double), ("l2", c_double), ("m1", c_double), ("m2", c_double), ("g0", c_double),
                ("Fc", c_double * 2), ("Fv", c_double * 2)]


@layout.mirrors("fto_profile")
class _Profile(ctypes.Structure):
    _fields_ = [("kind", c_int), ("joint", c_int), ("amplitude", c_double), ("start", c_double),
                ("end", c_double), ("freq", c_double), ("drop", c_int)]


@layout.mirrors("fto_plant_params")
class _PlantParams(ctypes.Structure):
    _fields_ = [("arm", _ArmParams), ("dt", c_double), ("substeps", c_int),
                ("q_start", c_double * 2), ("q_end", c_double * 2), ("move_time", c_double),
                ("kp", c_double * 2), ("kd", c_double * 2), ("ki", c_double * 2),
                ("gravity_compensation", c_int), ("n_profiles", c_int),
                ("profiles", _Profile * ARM_MAX_PROFILES),
                ("q_var", c_double), ("qd_var", c_double), ("tau_var", c_double),
                ("velocity_sensor", c_int), ("seed", c_ulonglong)]


def _library_path() -> Path:
    spec = importlib.util.find_spec("fto_fmi._fto_core")
    if spec is None or spec.origin is None or not Path(spec.origin).is_file():
        raise CoreError("the compiled core fto_fmi/_fto_core is missing; reinstall the package with "
                        "`pip install -e .` (a C compiler is needed at install time), "
                        "or use backend='reference'")
    return Path(spec.origin)


def _check_fresh(path: Path, src: Path | None = None) -> None:
    """In a source checkout (editable install), refuse a library older than its C sources (in ``src``)."""
    src = src or Path(__file__).resolve().parents[1] / "fmu" / "src"
    if not (src / "fto_core.c").is_file():
        return  # an installed wheel: the sources are not beside the package
    built = path.stat().st_mtime
    stale = [f.name for f in sorted(src.glob("fto_*.[ch]")) if f.stat().st_mtime > built]
    if stale:
        raise CoreError(f"the compiled core {path.name} is older than fmu/src/{', '.join(stale)}; rebuild it "
                        "with `.venv/bin/pip install -e .` (or `make` after touching setup.py)")


def _declare(lib: ctypes.CDLL, sigs: dict[str, tuple[object, list[object]]]) -> None:
    """Set each function's result and argument types: name → (restype, argtypes)."""
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args


_declared_groups: set[int] = set()


def lib_with(sigs: dict[str, tuple[object, list[object]]]) -> ctypes.CDLL:
    """The core library with the signatures of a module's own functions declared too (once per table), for
    the modules that bind more of the core (:mod:`fto_fmi.rbd`, :mod:`fto_fmi.robot_plant`)."""
    lib = _lib()
    if id(sigs) not in _declared_groups:
        _declare(lib, sigs)
        _declared_groups.add(id(sigs))
    return lib


@lru_cache(maxsize=1)
def _lib() -> ctypes.CDLL:
    """The loaded core library, with argument types declared (loaded once, on first use)."""
    path = _library_path()
    _check_fresh(path)
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise CoreError(f"cannot load the compiled core {path}: {exc}; reinstall the package") from exc
    dp = POINTER(c_double)
    msg = (c_char_p, c_size_t)
    sigs: dict[str, tuple[object, list[object]]] = {
        "fto_api_version": (c_int, []),
        "fto_state_size": (c_size_t, []),
        "fto_kind_name": (c_char_p, [c_int]),
        "fto_kind_from_name": (c_int, [c_char_p]),
        "fto_kind_family": (c_int, [c_int]),
        "fto_kind_n_states": (c_int, [c_int]),
        "fto_kind_n_gains": (c_int, [c_int]),
        "fto_kind_has_alpha": (c_int, [c_int]),
        "fto_gain_name": (c_char_p, [c_int, c_int]),
        "fto_gain_default": (c_double, [c_int, c_int]),
        "fto_alpha_low": (c_double, [c_int]),
        "fto_alpha_default": (c_double, [c_int]),
        "fto_spow": (c_double, [c_double, c_double]),
        "fto_kind_has_implicit": (c_int, [c_int]),
        "fto_scheme_name": (c_char_p, [c_int]),
        "fto_params_check": (c_int, [POINTER(_Params), *msg]),
        "fto_init": (c_int, [POINTER(_State), POINTER(_Params), *msg]),
        "fto_reset": (c_int, [POINTER(_State)]),
        "fto_start": (c_int, [POINTER(_State), POINTER(_Views), *msg]),
        "fto_advance": (c_int, [POINTER(_State), POINTER(_Views), c_double, *msg]),
        "fto_estimate": (c_int, [POINTER(_State), POINTER(_Views), dp, *msg]),
        "fto_stream_step": (c_int, [POINTER(_State), c_double, POINTER(_Views), dp, *msg]),
        "fto_run": (c_int, [POINTER(_State), c_size_t, dp, POINTER(_Views), dp, POINTER(c_size_t), *msg]),
        "fto_arm_terms": (c_int, [POINTER(_ArmParams), dp, dp, dp, POINTER(_TermsBuf), *msg]),
        "fto_plant_pid_from_bandwidth": (None, [POINTER(_PlantParams), dp, c_double]),
        "fto_plant_params_paper": (None, [POINTER(_PlantParams)]),
        "fto_plant_check": (c_int, [POINTER(_PlantParams), *msg]),
        "fto_plant_simulate": (c_int, [POINTER(_PlantParams), c_size_t, dp, dp, dp, dp, dp, dp, dp, *msg]),
    }
    _declare(lib, sigs)
    if lib.fto_api_version() < 2:
        raise CoreError(f"{path}: core API version {lib.fto_api_version()} is too old; reinstall the package")
    layout.verify(lib)  # every ctypes mirror against the C layout table (fto_layout.c)
    if lib.fto_state_size() != ctypes.sizeof(_State):
        raise CoreError(f"{path}: fto_state has {lib.fto_state_size()} bytes, core.py expects "
                        f"{ctypes.sizeof(_State)}; the library and fto_fmi/core.py are out of step, "
                        "reinstall")
    return lib


def _check(rc: int, buf: ctypes.Array, where: str) -> None:
    if rc != 0:
        text = buf.value.decode("utf-8", "replace") or f"{where}: error {_STATUS.get(rc, rc)}"
        raise CoreError(text)


def _dptr(arr: np.ndarray) -> ctypes._Pointer:  # type: ignore[name-defined]
    return arr.ctypes.data_as(POINTER(c_double))


@dataclass(frozen=True)
class KindInfo:
    """What the C core says about one observer kind (to compare with the reference classes)."""

    name: str
    kind: int
    family: str
    n_states: int
    gains: dict[str, float]
    alpha_low: float | None
    alpha_default: float
    schemes: tuple[str, ...] = ("euler",)


def kinds() -> list[KindInfo]:
    """Every observer kind of the C core, in its enum order."""
    lib = _lib()
    out = []
    for k in range(64):
        name = lib.fto_kind_name(k)
        if name is None:
            break
        gains = {lib.fto_gain_name(k, g).decode(): lib.fto_gain_default(k, g)
                 for g in range(lib.fto_kind_n_gains(k))}
        has_alpha = bool(lib.fto_kind_has_alpha(k))
        schemes = tuple(lib.fto_scheme_name(i).decode() for i in range(2 if lib.fto_kind_has_implicit(k) else 1))
        out.append(KindInfo(name.decode(), k, ("momentum", "velocity")[lib.fto_kind_family(k)],
                            lib.fto_kind_n_states(k), gains, lib.fto_alpha_low(k) if has_alpha else None,
                            lib.fto_alpha_default(k), schemes))
    return out


def spow(x: float, a: float) -> float:
    """The C core's signed power ⌈x⌋^a (exact for a = 1)."""
    return float(_lib().fto_spow(float(x), float(a)))


def state_size() -> int:
    """sizeof(fto_state), bytes (the FMU state an FMU serialises)."""
    return int(_lib().fto_state_size())


_FIELDS = {"momentum": ("p", "tau_p"), "velocity": ("q", "qd", "tau_a", "M", "Minv")}


class Stream:
    """One observer on the C core with :class:`~fto_fmi.observers.ReferenceStream` semantics.

    ``step(row)`` feeds sample k and returns τ̂_ext at t[k] (N·m); ``run(terms)`` does a block in one C
    call, continuing the state; ``reset()`` makes the next sample re-initialise. ``max_step`` (s): internal
    sub-step (None or 0: one step per sample interval); the step is ``observer.scheme``'s.
    """

    def __init__(self, observer: Observer, max_step: float | None = None) -> None:
        lib = _lib()
        self.observer = observer
        self.max_step = check_max_step(max_step)
        self.n = int(observer.n)
        self.family = observer.family
        kind = lib.fto_kind_from_name(observer.name.encode())
        if kind < 0:
            raise CoreError(f"the C core has no observer {observer.name!r}")
        gain_names = [lib.fto_gain_name(kind, g).decode() for g in range(lib.fto_kind_n_gains(kind))]
        if gain_names != list(observer.gains):
            raise CoreError(f"{observer.name}: the C core's gains {gain_names} differ from the reference's "
                            f"{list(observer.gains)}; rebuild the package")
        par = _Params(kind=kind, n=self.n, alpha=float(observer.alpha), max_step=self.max_step or 0.0,
                      scheme=SCHEMES.index(observer.scheme))
        if not 1 <= self.n <= MAX_JOINTS:
            raise CoreError(f"{observer.name}: the C core handles 1..{MAX_JOINTS} joints, got {self.n}; "
                            "use backend='reference' for larger robots")
        for g, key in enumerate(gain_names):
            values = np.asarray(observer.params[key], dtype=float).reshape(-1)
            if values.shape != (self.n,):
                raise CoreError(f"{observer.name}: gain {key} has {values.size} values for {self.n} joints")
            for j, v in enumerate(values):
                par.gain[g][j] = float(v)
        self._par = par
        self._state = _State()
        self._msg = ctypes.create_string_buffer(MSG_LEN)
        _check(lib.fto_init(self._state, byref(par), self._msg, MSG_LEN), self._msg, "fto_init")
        # one sample's terms and output in fixed buffers, so step() makes no ctypes objects per call
        n = self.n
        self._row = {name: np.zeros((n, n) if name in ("M", "Minv") else (n,))
                     for name in _FIELDS[self.family]}
        self._row_views = byref(self._views(self._row))
        self._row_out = np.empty(n)
        self._row_out_p = _dptr(self._row_out)
        self._state_ref = byref(self._state)
        self._step_fn = lib.fto_stream_step

    # ------------------------------------------------------------------ inputs
    def _arrays(self, terms: ObserverTerms, rows: int | None) -> dict[str, np.ndarray]:
        """The family's fields as C-contiguous float64 arrays, shapes checked ([rows, n] or [n])."""
        n, lead = self.n, (() if rows is None else (rows,))
        out = {}
        for name in _FIELDS[self.family]:
            value = getattr(terms, name)
            if value is None:
                raise CoreError(f"{self.observer.name} needs the {self.family} terms ({name} is missing); "
                                f"compute them with compute_terms(..., families=['{self.family}'])")
            arr = np.ascontiguousarray(value, dtype=np.float64)
            shape = lead + ((n, n) if name in ("M", "Minv") else (n,))
            if arr.shape != shape:
                raise CoreError(f"{self.observer.name}: term {name} has shape {arr.shape}, expected {shape}")
            out[name] = arr
        return out

    @staticmethod
    def _views(arrays: dict[str, np.ndarray]) -> _Views:
        views = _Views()
        for name, arr in arrays.items():
            setattr(views, name, arr.ctypes.data)
        return views

    # ------------------------------------------------------------------ stream / batch
    def _load_row(self, row: ObserverTerms) -> None:
        """Copy one sample's family fields into the fixed row buffers (``_row_views`` points at them)."""
        for name, dst in self._row.items():
            value = getattr(row, name)
            if value is None or np.shape(value) != dst.shape:
                self._arrays(row, None)  # raises the error that names the problem
            dst[...] = value

    def step(self, row: ObserverTerms) -> np.ndarray:
        """Feed one sample's terms (1-D fields, ``t`` a scalar); return τ̂_ext at its time, N·m, [n]."""
        self._load_row(row)
        rc = self._step_fn(self._state_ref, float(row.t), self._row_views, self._row_out_p,
                           self._msg, MSG_LEN)
        if rc != 0:
            _check(rc, self._msg, "fto_stream_step")
        return self._row_out.copy()

    def run(self, terms: ObserverTerms, out: np.ndarray | None = None) -> np.ndarray:
        """Feed a block of N samples (continuing the state); return τ̂_ext [N, n], N·m (one C call),
        written into ``out`` when given (a writeable C-contiguous float64 [N, n] array, e.g. rows of the
        caller's result: no copy of its own), else into a new array."""
        t = np.ascontiguousarray(terms.t, dtype=np.float64)
        if t.ndim != 1:
            raise CoreError(f"{self.observer.name}: t has shape {t.shape}, expected (N,)")
        arrays = self._arrays(terms, t.shape[0])
        if out is None:
            out = np.empty((t.shape[0], self.n))
        elif (out.shape != (t.shape[0], self.n) or out.dtype != np.float64 or not out.flags.c_contiguous
              or not out.flags.writeable):
            raise CoreError(f"{self.observer.name}: out must be a writeable C-contiguous float64 array of shape "
                            f"{(t.shape[0], self.n)}, got {out.dtype} {out.shape}")
        done = c_size_t(0)
        rc = _lib().fto_run(self._state, t.shape[0], _dptr(t), byref(self._views(arrays)), _dptr(out),
                            byref(done), self._msg, MSG_LEN)
        _check(rc, self._msg, "fto_run")
        return out

    def reset(self) -> None:
        """Forget the state: the next sample re-initialises the observer."""
        _lib().fto_reset(self._state)

    # ------------------------------------------------------------------ FMU-style stepping
    def start(self, row: ObserverTerms) -> None:
        """Initialise the state from one sample's terms (FMU: enter initialisation)."""
        self._load_row(row)
        _check(_lib().fto_start(self._state_ref, self._row_views, self._msg, MSG_LEN), self._msg, "fto_start")

    def advance(self, row: ObserverTerms, h: float) -> None:
        """Advance the state over h s with ``row``'s terms held (FMU: doStep(t, h))."""
        self._load_row(row)
        rc = _lib().fto_advance(self._state_ref, self._row_views, float(h), self._msg, MSG_LEN)
        _check(rc, self._msg, "fto_advance")

    def estimate(self, row: ObserverTerms | None = None) -> np.ndarray:
        """τ̂_ext (N·m, [n]) of the current state; ``row``: the current terms (velocity family, GMO, NDOB)."""
        if row is None:
            views = byref(_Views())
        else:
            self._load_row(row)
            views = self._row_views
        rc = _lib().fto_estimate(self._state_ref, views, self._row_out_p, self._msg, MSG_LEN)
        _check(rc, self._msg, "fto_estimate")
        return self._row_out.copy()

    @property
    def started(self) -> bool:
        """Whether the state has been initialised (by a first sample or :meth:`start`)."""
        return bool(self._state.started)

    @property
    def samples_seen(self) -> int:
        """Samples consumed by step/run since the last reset."""
        return int(self._state.n_samples)

    def states(self) -> np.ndarray:
        """The observer states z [n_states, n] (e.g. FTO: p̂ N·m·s and τ̂_d N·m; see the reference class's
        ``state_names``), a copy."""
        z = np.ctypeslib.as_array(self._state.z)
        return z[: self._state.n_states, : self.n].copy()

    def __getstate__(self) -> tuple[Observer, float | None, bytes]:
        """Pickle support (e.g. for process pools): the observer, max_step and the C state bytes."""
        return (self.observer, self.max_step, self.get_state())

    def __setstate__(self, state: tuple[Observer, float | None, bytes]) -> None:
        observer, max_step, data = state
        self.__init__(observer, max_step)  # type: ignore[misc]
        self.set_state(data)

    def get_state(self) -> bytes:
        """The whole C state (parameters, z, held sample) as bytes."""
        return bytes(self._state)

    def set_state(self, data: bytes) -> None:
        """Restore a state from :meth:`get_state` of a stream of the same observer."""
        size = ctypes.sizeof(self._state)
        if len(data) != size:
            raise CoreError(f"state has {len(data)} bytes, expected {size} (from Stream.get_state)")
        head = ctypes.sizeof(_Params)
        if bytes(data[:head]) != bytes(self._state)[:head]:
            raise CoreError(f"{self.observer.name}: the state belongs to an observer with other parameters")
        ctypes.memmove(ctypes.addressof(self._state), data, size)


def run(observer: Observer, terms: ObserverTerms, max_step: float | None = None) -> np.ndarray:
    """τ̂_ext [N, n] (N·m) of ``observer`` over every sample of ``terms``, on the C core."""
    return Stream(observer, max_step).run(terms)


def per_step_us(observer: Observer, terms: ObserverTerms, max_step: float | None = None,
                repeat: int = 3) -> float:
    """Wall time of the core per sample, µs: best of ``repeat`` batch runs over ``terms`` (for reports)."""
    import time

    if len(terms) == 0 or repeat < 1:
        raise ParameterError(f"per_step_us needs samples and repeat >= 1, got {len(terms)}, {repeat}")
    best = math.inf
    for _ in range(repeat):
        stream = Stream(observer, max_step)
        t0 = time.perf_counter()
        stream.run(terms)
        best = min(best, time.perf_counter() - t0)
    return best / len(terms) * 1e6


# ---------------------------------------------------------------------- the planar arm in C
def _arm_params(params: Planar2Params | None = None, friction: Friction | None = None) -> _ArmParams:
    from .robots.planar2 import Planar2Params

    p = params or Planar2Params()
    arm = _ArmParams(l1=p.l1, l2=p.l2, m1=p.m1, m2=p.m2, g0=p.g0)
    if friction is not None:
        for j in range(2):
            arm.Fc[j] = float(friction.fc[j])
            arm.Fv[j] = float(friction.fv[j])
    return arm


class ArmTerms:
    """The C planar arm's terms (``fto_arm_terms``, what the FtoObserver FMU computes for each new input) of one
    sample at a time, through buffers made once: ``row(q, qd, tau)`` ([2] rad, rad/s, N·m) is the
    :class:`ObserverTerms` row of both families (``t`` = 0), the row :func:`arm_terms_c` gives for that sample."""

    def __init__(self, params: Planar2Params | None = None, friction: Friction | None = None) -> None:
        self._fn = _lib().fto_arm_terms
        self._arm_params = _arm_params(params, friction)
        self._arm = byref(self._arm_params)
        self._inputs = np.zeros((3, 2))
        self._in_ptrs = [_dptr(self._inputs[i]) for i in range(3)]
        buf = self._buf = _TermsBuf()
        self._buf_ref = byref(buf)
        self._out = {key: np.ctypeslib.as_array(getattr(buf, key)) for key in ("p", "tau_p", "tau_a", "M", "Minv")}
        self._msg = ctypes.create_string_buffer(MSG_LEN)
        self._t = np.zeros(1)[0]  # the 0-d time of a row, as ObserverTerms.row gives it

    def row(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> ObserverTerms:
        """Both families' terms of one sample (fresh arrays: p, τ_p, τ_a [2], M, M⁻¹ [2, 2]; q, q̇ copies)."""
        ins = self._inputs
        ins[0], ins[1], ins[2] = q, qd, tau
        rc = self._fn(self._arm, *self._in_ptrs, self._buf_ref, self._msg, MSG_LEN)
        if rc != 0:
            raise CoreError(self._msg.value.decode())
        out = self._out
        return ObserverTerms(self._t, out["p"][:2].copy(), out["tau_p"][:2].copy(), ins[0].copy(), ins[1].copy(),
                             out["tau_a"][:2].copy(), out["M"][:4].reshape(2, 2).copy(),
                             out["Minv"][:4].reshape(2, 2).copy())


def arm_terms_c(t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                params: Planar2Params | None = None, friction: Friction | None = None) -> ObserverTerms:
    """Both families' terms of a planar-arm record ([N, 2] q rad, q̇ rad/s, τ N·m), computed by the C arm
    (``fto_arm_terms``, what the FtoObserver FMU uses). One C call per sample (for checks, not speed)."""
    q, qd, tau = (np.ascontiguousarray(a, dtype=np.float64) for a in (q, qd, tau))
    if not (q.shape == qd.shape == tau.shape and q.ndim == 2 and q.shape[1] == 2):
        raise CoreError(f"arm_terms_c: q, qd, tau must all be [N, 2], got {q.shape}, {qd.shape}, {tau.shape}")
    arm = ArmTerms(params, friction)
    n_rows = q.shape[0]
    out = {k: np.empty((n_rows, 2)) for k in ("p", "tau_p", "tau_a")}
    out.update(M=np.empty((n_rows, 2, 2)), Minv=np.empty((n_rows, 2, 2)))
    for k in range(n_rows):
        try:
            x = arm.row(q[k], qd[k], tau[k])
        except CoreError as exc:
            raise CoreError(f"sample {k}: {exc}") from None
        for key in out:
            out[key][k] = getattr(x, key)
    return ObserverTerms(np.asarray(t, dtype=float), out["p"], out["tau_p"], q, qd, out["tau_a"], out["M"],
                         out["Minv"])


def _profile_c(prof: object, c: _Profile) -> None:
    """Fill the C profile ``c`` from a disturbance profile of fto_fmi.sim.disturbances (its ``c_fields``)."""
    fields = getattr(prof, "c_fields", None)
    if fields is None:
        raise ParameterError(f"the C plant has no {type(prof).__name__} disturbance; "
                             "use Step, Ramp, Sine, CollisionImpulse or Contact")
    c.kind, c.joint, c.amplitude, c.start, c.end, c.freq, c.drop = fields()


def plant_params(scenario: Scenario, seed: int = 0, noise: bool = True) -> _PlantParams:
    """The C plant's parameters for ``scenario`` (PID gains from its bandwidth, computed in C)."""
    lib = _lib()
    if len(scenario.q_start) != 2:
        raise ParameterError(f"the C plant is the 2-link arm; scenario {scenario.name} has "
                             f"{len(scenario.q_start)} joints")
    p = _PlantParams(arm=_arm_params(scenario.arm), dt=scenario.dt, substeps=scenario.plant_substeps,
                     move_time=scenario.move_time, gravity_compensation=int(scenario.gravity_compensation),
                     velocity_sensor=int(scenario.noise.velocity == "sensor"), seed=int(seed) & (2**64 - 1))
    for j in range(2):
        p.q_start[j], p.q_end[j] = scenario.q_start[j], scenario.q_end[j]
    q_s = (c_double * 2)(*scenario.q_start)
    lib.fto_plant_pid_from_bandwidth(byref(p), q_s, float(scenario.pid_bandwidth))
    if noise:
        p.q_var, p.qd_var, p.tau_var = scenario.noise.q_var, scenario.noise.qd_var, scenario.noise.tau_var
    if len(scenario.disturbances) > ARM_MAX_PROFILES:
        raise ParameterError(f"the C plant takes at most {ARM_MAX_PROFILES} disturbance profiles, "
                             f"scenario {scenario.name} has {len(scenario.disturbances)}")
    for i, prof in enumerate(scenario.disturbances):
        _profile_c(prof, p.profiles[i])
    p.n_profiles = len(scenario.disturbances)
    msg = ctypes.create_string_buffer(MSG_LEN)
    _check(lib.fto_plant_check(byref(p), msg, MSG_LEN), msg, "fto_plant_check")
    return p


def pid_gains_c(scenario: Scenario) -> dict[str, list[float]]:
    """The PID gains the C plant derives from the scenario's bandwidth (to compare with Python's)."""
    p = plant_params(scenario, noise=False)
    return {"kp": list(p.kp), "kd": list(p.kd), "ki": list(p.ki)}


def simulate_arm_c(scenario: Scenario, seed: int = 0, noise: bool = True) -> SimRun:
    """Run the C TwoLinkArm plant on ``scenario`` (as ``scenario.run(seed)`` does in Python).

    With ``noise=False`` it must agree with ``scenario.without_noise().run()`` to ~1e-9; with noise the
    C generator's stream differs from numpy's (same variances).
    """
    from .samples import JointSamples
    from .sim.arm import SimRun

    p = plant_params(scenario, seed, noise)
    steps = int(round(scenario.duration / scenario.dt)) + 1
    arrs = {k: np.empty((steps, 2)) for k in ("q", "qd", "tau", "tau_d", "q_m", "qd_m", "tau_m")}
    msg = ctypes.create_string_buffer(MSG_LEN)
    order = ("q", "qd", "tau", "tau_d", "q_m", "qd_m", "tau_m")
    rc = _lib().fto_plant_simulate(byref(p), steps, *(_dptr(arrs[k]) for k in order), msg, MSG_LEN)
    _check(rc, msg, "fto_plant_simulate")
    t = np.arange(steps) * scenario.dt
    names = scenario.robot().joint_names
    tag = f"c-plant:{scenario.name}:seed{seed}" if noise else f"c-plant:{scenario.name}:noiseless"
    samples = JointSamples(t, arrs["q_m"], arrs["qd_m"], arrs["tau_m"], names, arrs["tau_d"], source=tag)
    return SimRun(samples, arrs["q"], arrs["qd"], arrs["tau"], arrs["tau_d"])
