"""The 2-link arm's simulator on the C plant (``fmu/src/fto_arm.c``, the TwoLinkArm FMU's plant).

- :func:`simulate_scenario` — a whole run (one C call), what :meth:`Scenario.run` returns;
- :class:`CPlant` — the same plant one sample at a time (``sim-arm`` steps it as the clock runs), with the
  reflexes ``stop`` and ``retract`` (:meth:`CPlant.reflex`);
- :func:`evaluate_profiles` — the disturbance profiles' maths (``fto_profiles_eval``), the one implementation
  the Python plant (:mod:`fto_fmi.sim.arm`, now only the test oracle) evaluates too.

The measurement noise is numpy's: the standard normal deviates come from ``numpy.random.default_rng(seed)``
in the order the Python plant draws them (per sample: q noise per joint, q̇ noise per joint with a velocity
sensor, τ noise per joint; a variance of 0 draws nothing), so a seed gives the same record on either plant
(to rounding) and the shipped logs did not change. The C plant's own generator (xoshiro256**) is the FMU's.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_void_p
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from .. import core, layout
from ..errors import CoreError, ParameterError

if TYPE_CHECKING:
    from .arm import SimRun
    from .disturbances import CFields
    from .scenarios import Scenario

#: Reflexes of the C plant (fto_reflex of fmu/src/fto_arm.h).
REFLEXES: dict[str, int] = {"stop": 1, "retract": 2}


@layout.mirrors("fto_plant_out")
class PlantOut(ctypes.Structure):
    """One sample's outputs: t (s), true q (rad), q̇ (rad/s), commanded τ, true τ_d, measured q_m, q̇_m, τ_m
    (N·m for torques), each of the 2 joints."""

    _fields_ = [("t", c_double)] + [(name, c_double * 2) for name in
                                    ("q", "qd", "tau", "tau_d", "q_m", "qd_m", "tau_m")]


@lru_cache(maxsize=1)
def _lib() -> ctypes.CDLL:
    """The core library with the plant's v2 functions declared."""
    lib = core._lib()
    dp = POINTER(c_double)
    msg = (c_char_p, c_size_t)
    pp = POINTER(core._PlantParams)
    sigs: dict[str, tuple[object, list[object]]] = {
        "fto_plant_size": (c_size_t, []),
        "fto_plant_output": (c_int, [c_void_p, POINTER(PlantOut)]),
        "fto_plant_n_deviates": (c_int, [pp]),
        "fto_plant_init_dev": (c_int, [c_void_p, pp, dp, *msg]),
        "fto_plant_advance_dev": (c_int, [c_void_p, dp, *msg]),
        "fto_plant_simulate_dev": (c_int, [pp, c_size_t, dp, dp, dp, dp, dp, dp, dp, dp, *msg]),
        "fto_plant_reflex": (c_int, [c_void_p, c_int, *msg]),
        # addresses of numpy buffers (c_void_p: the Python plant calls it at every RK4 stage)
        "fto_profiles_eval": (c_int, [POINTER(core._Profile), c_int, c_int, c_size_t, c_void_p, c_void_p,
                                      c_void_p, c_void_p, *msg]),
    }
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args
    return lib


def _dptr(arr: np.ndarray | None) -> ctypes._Pointer | None:  # type: ignore[name-defined]
    return None if arr is None else arr.ctypes.data_as(POINTER(c_double))


def _raise(rc: int, buf: ctypes.Array, where: str) -> None:  # type: ignore[type-arg]
    if rc != 0:
        raise CoreError(f"{where}: {buf.value.decode(errors='replace')}")


#: Message buffer of fto_profiles_eval (only its errors write it).
_MSG = ctypes.create_string_buffer(core.MSG_LEN)


@lru_cache(maxsize=64)
def _profiles(fields: tuple[CFields, ...]) -> ctypes.Array:  # type: ignore[type-arg]
    """The C array of profiles ``fields`` (made once per distinct set: the Python plant asks at every stage)."""
    profs = (core._Profile * max(1, len(fields)))()
    for c, (kind, joint, amplitude, start, end, freq, drop) in zip(profs, fields, strict=False):
        c.kind, c.joint, c.amplitude, c.start, c.end, c.freq, c.drop = kind, joint, amplitude, start, end, freq, drop
    return profs


def evaluate_profiles(fields: Sequence[CFields], n: int, t: np.ndarray, q: np.ndarray | None,
                      qd: np.ndarray | None) -> np.ndarray:
    """τ_d [..., n] (N·m) of the C profiles ``fields`` at t [...] (s); q, q̇ [..., n] (rad, rad/s) or None
    when no profile is a contact."""
    t_arr = np.array(t, dtype=np.float64, order="C")  # keeps a 0-d t 0-d (ascontiguousarray would not)
    rows = t_arr.size
    profs = _profiles(tuple(fields))
    shape = t_arr.shape + (n,)
    qs = [None if x is None else np.ascontiguousarray(x if np.shape(x) == shape else np.broadcast_to(x, shape),
                                                      dtype=np.float64) for x in (q, qd)]
    out = np.empty(shape)
    rc = _lib().fto_profiles_eval(profs, len(fields), n, rows, t_arr.ctypes.data,
                                  None if qs[0] is None else qs[0].ctypes.data,
                                  None if qs[1] is None else qs[1].ctypes.data, out.ctypes.data, _MSG, core.MSG_LEN)
    if rc != 0:
        raise ParameterError(_MSG.value.decode(errors="replace"))
    return out


class InstantProfiles:
    """:func:`evaluate_profiles` at one instant (t a float, q and q̇ of shape [n]) on buffers made once: the
    same C call, without the per-call array making (the Python plant asks at every RK4 stage)."""

    def __init__(self, fields: Sequence[CFields], n: int) -> None:
        self._profs = _profiles(tuple(fields))
        self._count, self._n = len(fields), n
        self._t, self._q, self._qd, self._out = np.zeros(1), np.zeros(n), np.zeros(n), np.zeros(n)
        self._ptrs = tuple(a.ctypes.data for a in (self._t, self._q, self._qd, self._out))
        self._fn = _lib().fto_profiles_eval

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ_d [n] (N·m) at t (s), q [n] (rad), q̇ [n] (rad/s): a new array."""
        self._t[0] = t
        self._q[:] = q
        self._qd[:] = qd
        rc = self._fn(self._profs, self._count, self._n, 1, *self._ptrs, _MSG, core.MSG_LEN)
        if rc != 0:
            raise ParameterError(_MSG.value.decode(errors="replace"))
        return self._out.copy()


def plant_params(scenario: Scenario, seed: int = 0, noise: bool = True) -> core._PlantParams:
    """The C plant's parameters of ``scenario`` (every disturbance a C profile)."""
    return core.plant_params(scenario, seed, noise)


def n_deviates(p: core._PlantParams) -> int:
    """Standard normal deviates the plant draws per sample."""
    return int(_lib().fto_plant_n_deviates(byref(p)))


def _rng(seed: int | None) -> np.random.Generator:
    return np.random.default_rng(seed)


def simulate_scenario(scenario: Scenario, seed: int | None = 0, noise: bool = True,
                      source: str | None = None) -> SimRun:
    """Run ``scenario`` on the C plant with numpy's noise of ``seed`` (as the Python plant draws it)."""
    from ..samples import JointSamples
    from .arm import SimRun

    p = plant_params(scenario, 0, noise)
    steps = int(round(scenario.duration / scenario.dt)) + 1
    m = n_deviates(p)
    dev = np.ascontiguousarray(_rng(seed).standard_normal((steps, m))) if m else None
    order = ("q", "qd", "tau", "tau_d", "q_m", "qd_m", "tau_m")
    arrs = {k: np.empty((steps, 2)) for k in order}
    msg = ctypes.create_string_buffer(core.MSG_LEN)
    rc = _lib().fto_plant_simulate_dev(byref(p), steps, _dptr(dev), *(_dptr(arrs[k]) for k in order), msg,
                                       core.MSG_LEN)
    if rc != 0:
        raise ParameterError(f"simulate: {msg.value.decode(errors='replace')}")
    t = np.arange(steps) * scenario.dt
    names = scenario.robot().joint_names
    tag = source or f"scenario:{scenario.name}:seed{seed}"
    samples = JointSamples(t, arrs["q_m"], arrs["qd_m"], arrs["tau_m"], names, arrs["tau_d"], source=tag)
    return SimRun(samples, arrs["q"], arrs["qd"], arrs["tau"], arrs["tau_d"])


class CPlant:
    """The scenario's C plant one sample at a time: :attr:`out` is sample k's outputs, :meth:`advance` goes
    to k + 1, :meth:`reflex` starts ``stop`` or ``retract`` from the next sample. Noise as
    :func:`simulate_scenario` (same seed, same record), drawn ``chunk`` samples at a time."""

    def __init__(self, scenario: Scenario, seed: int | None = 0, noise: bool = True, chunk: int = 1024) -> None:
        lib = _lib()
        self.scenario = scenario
        self.dt = float(scenario.dt)
        self._p = plant_params(scenario, 0, noise)
        self._m = n_deviates(self._p)
        self._rng = _rng(seed)
        self._chunk = max(1, int(chunk))
        self._dev = np.empty((0, self._m))
        self._rows: ctypes.Array | None = None  # type: ignore[type-arg]  # self._dev's rows, for C
        self._row = 0
        self._state = ctypes.create_string_buffer(int(lib.fto_plant_size()))
        self._msg = ctypes.create_string_buffer(core.MSG_LEN)
        self.out = PlantOut()
        self.k = 0
        self.reflex_kind: str | None = None
        self.reflex_sample: int | None = None
        _raise(lib.fto_plant_init_dev(self._state, byref(self._p), self._next_dev(), self._msg, core.MSG_LEN),
               self._msg, "plant")
        lib.fto_plant_output(self._state, byref(self.out))

    def _next_dev(self) -> ctypes.Array | None:  # type: ignore[type-arg]
        """The next row of deviates, as a ctypes array over the chunk's memory (an array of c_double passes
        for a double pointer; indexing it costs far less than a cast per sample)."""
        if self._m == 0:
            return None
        if self._row >= len(self._dev):
            self._dev = np.ascontiguousarray(self._rng.standard_normal((self._chunk, self._m)))
            self._rows = (c_double * self._m * self._chunk).from_buffer(self._dev)  # type: ignore[arg-type]
            self._row = 0
        assert self._rows is not None
        row = self._rows[self._row]
        self._row += 1
        return row

    def advance(self) -> PlantOut:
        """Integrate over [t_k, t_k + dt] and compute sample k + 1 (returned, also in :attr:`out`)."""
        lib = _lib()
        rc = lib.fto_plant_advance_dev(self._state, self._next_dev(), self._msg, core.MSG_LEN)
        if rc != 0:
            raise ParameterError(f"simulate: {self._msg.value.decode(errors='replace')}")
        lib.fto_plant_output(self._state, byref(self.out))
        self.k += 1
        return self.out

    def reflex(self, kind: str) -> int:
        """Start reflex ``kind`` (stop, retract) from the next sample; returns that sample's index.
        A second reflex is refused (:class:`ParameterError`)."""
        if kind not in REFLEXES:
            raise ParameterError(f"reflex must be one of {', '.join(REFLEXES)}, got {kind!r}")
        rc = _lib().fto_plant_reflex(self._state, REFLEXES[kind], self._msg, core.MSG_LEN)
        if rc != 0:
            raise ParameterError(self._msg.value.decode(errors="replace"))
        self.reflex_kind, self.reflex_sample = kind, self.k + 1
        return self.k + 1

    @property
    def t(self) -> float:
        """Time of the current sample, s."""
        return float(self.out.t)

