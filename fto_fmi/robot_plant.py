"""Python face of the n-joint C plant (``fmu/src/fto_plant_n.c``, compiled into the core library): a URDF
robot (its C tables, :class:`fto_fmi.rbd.RobotTables`) under computed-torque or PID tracking of a quintic,
joint-torque profiles and forces on links (collisions, payloads), seeded noise — the Arm_<robot> FMU's
model, and what :mod:`fto_fmi.sim.nlink` runs.

:func:`plant_params` fills the C parameter block; :func:`simulate_robot_c` runs a whole record in one C call
and returns a :class:`~fto_fmi.sim.arm.SimRun`; :class:`SteppedRobotPlant` is the same plant one sample at a
time (``sim-arm`` steps it as the clock runs; sample k equals sample k of the batch, bit for bit, the same C
code). Units: rad, rad/s, N·m, N, m, kg, s.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_ulonglong, c_void_p
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import core, layout, rbd
from .errors import ParameterError

if TYPE_CHECKING:
    from .sim.arm import SimRun

MAX_PROFILES = 8  # FTO_PLANT_N_MAX_PROFILES
MAX_FORCES = 4  # FTO_PLANT_N_MAX_FORCES
COMPUTED_TORQUE, PID = 0, 1  # fto_control_kind
STEP, IMPULSE = 1, 4  # fto_profile_kind of a force's time shape
_NJ = rbd.MAX_JOINTS


@layout.mirrors("fto_link_force")
class _LinkForce(ctypes.Structure):
    _fields_ = [("body", c_int), ("rot", c_double * 9), ("trans", c_double * 3), ("point", c_double * 3),
                ("force", c_double * 3), ("shape", core._Profile)]


@layout.mirrors("fto_plant_n_params")
class _PlantNParams(ctypes.Structure):
    _fields_ = [("robot", rbd._Robot), ("dt", c_double), ("substeps", c_int), ("q_start", c_double * _NJ),
                ("q_end", c_double * _NJ), ("move_time", c_double), ("control", c_int),
                ("bandwidth", c_double), ("zeta", c_double), ("kp", c_double * _NJ), ("kd", c_double * _NJ),
                ("ki", c_double * _NJ), ("gravity_compensation", c_int), ("n_profiles", c_int),
                ("profiles", core._Profile * MAX_PROFILES), ("n_forces", c_int),
                ("forces", _LinkForce * MAX_FORCES), ("q_var", c_double), ("qd_var", c_double),
                ("tau_var", c_double), ("velocity_sensor", c_int), ("seed", c_ulonglong)]


_dp = POINTER(c_double)
_MSG = (c_char_p, c_size_t)
_SIGS: dict[str, tuple[object, list[object]]] = {
    "fto_plant_n_check": (c_int, [POINTER(_PlantNParams), *_MSG]),
    "fto_plant_n_pid_from_bandwidth": (c_int, [POINTER(_PlantNParams), _dp, c_double]),
    "fto_plant_n_simulate": (c_int, [POINTER(_PlantNParams), c_size_t, *([_dp] * 7), *_MSG]),
    "fto_plant_n_size": (c_size_t, []),
    "fto_plant_n_init": (c_int, [c_void_p, POINTER(_PlantNParams), *_MSG]),
    "fto_plant_n_advance": (c_int, [c_void_p, *_MSG]),
    "fto_plant_n_measured": (c_int, [c_void_p, c_void_p]),
}


def _lib() -> ctypes.CDLL:
    return core.lib_with(_SIGS)


@dataclass(frozen=True)
class LinkForce:
    """A force on a point of a link for the C plant: ``τ_d = J(q)ᵀ (shape(t) · force)``.

    ``link`` a link of the robot's tables (``RobotTables.links``), ``point`` m in the link frame, ``force``
    N in world axes; the time shape is a half-sine impulse from ``start`` lasting ``width`` s (a collision)
    or, with ``width`` None, a step on [start, end) (a payload's weight)."""

    link: str
    force: tuple[float, float, float]
    start: float
    width: float | None = None
    end: float = math.inf
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _force_c(tables: rbd.RobotTables, f: LinkForce, c: _LinkForce) -> None:
    if f.link not in tables.links:
        raise ParameterError(f"force on {f.link!r}: no such link in the robot's tables; links are "
                             f"{sorted(tables.links)}")
    body, R, tr = tables.links[f.link]
    c.body = int(body)
    for a in range(9):
        c.rot[a] = float(np.asarray(R, dtype=float).reshape(9)[a])
    for a in range(3):
        c.trans[a], c.point[a], c.force[a] = float(tr[a]), float(f.point[a]), float(f.force[a])
    if f.width is None:
        c.shape.kind, c.shape.amplitude, c.shape.start, c.shape.end = STEP, 1.0, f.start, f.end
    else:
        c.shape.kind, c.shape.amplitude, c.shape.start, c.shape.end, c.shape.freq = (IMPULSE, 1.0, f.start,
                                                                                     math.inf, f.width)


def plant_params(tables: rbd.RobotTables, *, q_start: Sequence[float], q_end: Sequence[float],
                 move_time: float, dt: float, substeps: int, control: int = COMPUTED_TORQUE,
                 bandwidth: float = 25.0, zeta: float = 1.0, gravity_compensation: bool = False,
                 profiles: Sequence[Any] = (), forces: Sequence[LinkForce] = (), q_var: float = 0.0,
                 qd_var: float = 0.0, tau_var: float = 0.0, velocity_sensor: bool = False,
                 seed: int = 0) -> _PlantNParams:
    """The C plant's checked parameter block (PID gains, for ``control=PID``, from ``bandwidth`` in C).

    ``profiles``: joint-torque profiles of :mod:`fto_fmi.sim.disturbances` (Step, Ramp, Sine,
    CollisionImpulse); ``forces``: :class:`LinkForce`. A bad value is a :class:`ParameterError`."""
    n = tables.n
    if len(q_start) != n or len(q_end) != n:
        raise ParameterError(f"robot plant: q_start/q_end have {len(q_start)}/{len(q_end)} values, the robot "
                             f"{list(tables.joint_names)} has {n} joints")
    if len(profiles) > MAX_PROFILES or len(forces) > MAX_FORCES:
        raise ParameterError(f"robot plant: at most {MAX_PROFILES} joint profiles and {MAX_FORCES} link forces "
                             f"(got {len(profiles)}, {len(forces)})")
    p = _PlantNParams(robot=tables.to_struct(), dt=dt, substeps=int(substeps), move_time=move_time,
                      control=int(control), bandwidth=bandwidth, zeta=zeta,
                      gravity_compensation=int(gravity_compensation), q_var=q_var, qd_var=qd_var,
                      tau_var=tau_var, velocity_sensor=int(velocity_sensor), seed=int(seed) & (2**64 - 1))
    for j in range(n):
        p.q_start[j], p.q_end[j] = float(q_start[j]), float(q_end[j])
    lib = _lib()
    if control == PID:
        q_s = (c_double * _NJ)(*(float(v) for v in q_start))
        if lib.fto_plant_n_pid_from_bandwidth(byref(p), q_s, float(bandwidth)) != 0:
            raise ParameterError("robot plant: PID gains from the bandwidth failed (robot tables)")
    for i, prof in enumerate(profiles):
        core._profile_c(prof, p.profiles[i])
    p.n_profiles = len(profiles)
    for i, f in enumerate(forces):
        _force_c(tables, f, p.forces[i])
    p.n_forces = len(forces)
    msg = ctypes.create_string_buffer(core.MSG_LEN)
    if lib.fto_plant_n_check(byref(p), msg, core.MSG_LEN) != 0:
        raise ParameterError(msg.value.decode("utf-8", "replace"))
    return p


def simulate_robot_c(tables: rbd.RobotTables, params: _PlantNParams, steps: int, source: str = "c-plant"
                     ) -> SimRun:
    """Run ``steps`` samples (k = 0 … steps − 1, t = k·dt) of the C plant in one call."""
    from .samples import JointSamples
    from .sim.arm import SimRun

    n = tables.n
    order = ("q", "qd", "tau", "tau_d", "q_m", "qd_m", "tau_m")
    arrs = {k: np.empty((steps, n)) for k in order}
    msg = ctypes.create_string_buffer(core.MSG_LEN)
    rc = _lib().fto_plant_n_simulate(byref(params), steps, *(arrs[k].ctypes.data_as(_dp) for k in order), msg,
                                     core.MSG_LEN)
    if rc != 0:
        raise ParameterError(f"robot plant: {msg.value.decode('utf-8', 'replace')}")
    t = np.arange(steps) * params.dt
    samples = JointSamples(t, arrs["q_m"], arrs["qd_m"], arrs["tau_m"], tables.joint_names, arrs["tau_d"],
                           source=source)
    return SimRun(samples, arrs["q"], arrs["qd"], arrs["tau"], arrs["tau_d"])


class SteppedRobotPlant:
    """The C plant of ``params`` one sample at a time: :attr:`row` holds sample k — t (s), then the measured
    q (rad), q̇ (rad/s), τ (N·m) and the true τ_d (N·m), n values each — and :meth:`advance` goes to k + 1."""

    def __init__(self, params: _PlantNParams) -> None:
        lib = _lib()
        self.n = int(params.robot.n)
        self._state = ctypes.create_string_buffer(int(lib.fto_plant_n_size()))
        self._msg = ctypes.create_string_buffer(core.MSG_LEN)
        self.row = np.zeros(1 + 4 * self.n)
        self._row_p = int(self.row.ctypes.data)
        if lib.fto_plant_n_init(self._state, byref(params), self._msg, core.MSG_LEN) != 0:  # params copied in
            raise ParameterError(f"robot plant: {self._msg.value.decode('utf-8', 'replace')}")
        lib.fto_plant_n_measured(self._state, self._row_p)
        self.k = 0
        self._lib = lib

    def advance(self) -> np.ndarray:
        """Integrate to sample k + 1; its :attr:`row` (returned)."""
        if self._lib.fto_plant_n_advance(self._state, self._msg, core.MSG_LEN) != 0:
            raise ParameterError(f"robot plant, sample {self.k + 1}: {self._msg.value.decode('utf-8', 'replace')}")
        self._lib.fto_plant_n_measured(self._state, self._row_p)
        self.k += 1
        return self.row

    @property
    def t(self) -> float:
        """Time of the current sample, s."""
        return float(self.row[0])
