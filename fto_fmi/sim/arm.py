"""The simulated arm in Python: RK4 plant at a fine internal step, a controller at the sample rate,
disturbances and seeded measurement noise. Output: :class:`JointSamples` of what a robot would log, plus the
truth. For the 2-link scenarios this is the test oracle of the C plant (:mod:`fto_fmi.sim.c_plant`, what
:meth:`Scenario.run` uses; :meth:`Scenario.run_python` runs this one, same noise draws); the n-DOF scenarios
(:mod:`fto_fmi.sim.nlink`) still run here.

Per sample k (t_k = k·dt from an integer counter):

1. measure: ``q_m = q + n_q``; velocity by backward difference of q_m (or a noisy velocity sensor);
2. control: ``τ_k = controller(ref(t_k), q_m, q̇_m)``; measured torque ``τ_m = τ_k + n_τ``;
3. truth: ``τ_d(t_k, q, q̇)`` is logged as ``tau_ext_ref``;
4. plant: RK4 over [t_k, t_k + dt] in ``plant_substeps`` equal steps, τ_k held, τ_d at the stage times.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import ParameterError
from ..robots.base import RobotModel
from ..samples import JointSamples
from .controller import PID
from .disturbances import Disturbances
from .trajectory import Quintic


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise variances: q in rad², q̇ in (rad/s)², τ in (N·m)².

    ``velocity``: ``"difference"`` (backward difference of the noisy position, as encoders give it) or
    ``"sensor"`` (true velocity plus noise of variance ``qd_var``).
    """

    q_var: float = 0.0
    qd_var: float = 0.0
    tau_var: float = 0.0
    velocity: Literal["difference", "sensor"] = "difference"

    def __post_init__(self) -> None:
        for name in ("q_var", "qd_var", "tau_var"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ParameterError(f"noise: {name} must be finite and >= 0, got {getattr(self, name)}")
        if self.velocity not in ("difference", "sensor"):
            raise ParameterError(f"noise: velocity must be 'difference' or 'sensor', got {self.velocity!r}")


@dataclass(frozen=True)
class SimRun:
    """A simulated record: what was measured (``samples``, with τ_d as reference) and the true state."""

    samples: JointSamples
    q: np.ndarray        #: true position [N, n], rad
    qd: np.ndarray       #: true velocity [N, n], rad/s
    tau: np.ndarray      #: commanded torque [N, n], N·m
    tau_d: np.ndarray    #: true external torque [N, n], N·m


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge–Kutta step of ẋ = f(t, x)."""
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def simulate(robot: RobotModel, *, duration: float, dt: float, q0: np.ndarray,
             reference: Quintic | None = None, controller: PID | None = None,
             disturbances: Disturbances | None = None, noise: Noise | None = None,
             plant_substeps: int = 2, seed: int | None = 0, qd0: np.ndarray | None = None,
             source: str = "sim") -> SimRun:
    """Run the arm for ``duration`` s at sample time ``dt`` s from rest at ``q0`` (rad)."""
    if not (dt > 0 and duration >= 0 and plant_substeps >= 1):
        raise ParameterError(f"simulate: need dt > 0, duration >= 0, plant_substeps >= 1; "
                             f"got {dt}, {duration}, {plant_substeps}")
    if controller is not None and reference is None:
        raise ParameterError("simulate: a controller needs a reference trajectory")
    n = robot.n
    noise = noise or Noise()
    dist = disturbances or Disturbances(n)
    rng = np.random.default_rng(seed)
    steps = int(round(duration / dt)) + 1
    x = np.concatenate([np.asarray(q0, dtype=float), np.zeros(n) if qd0 is None else np.asarray(qd0, float)])
    if x.shape != (2 * n,):
        raise ParameterError(f"simulate: q0 must have {n} values, got {np.shape(q0)}")
    out = {k: np.empty((steps, n)) for k in ("q", "qd", "tau", "tau_d", "q_m", "qd_m", "tau_m")}
    if controller is not None:
        controller.reset()
    sd_q, sd_qd, sd_tau = np.sqrt([noise.q_var, noise.qd_var, noise.tau_var])
    q_m_prev: np.ndarray | None = None
    hs = dt / plant_substeps
    t_arr = np.arange(steps) * dt  # t_k = k·dt, the same products as the loop's
    # the reference at every t_k in one call (the same elementwise maths as one call per sample)
    ref_q, ref_qd, _ = reference(t_arr) if reference is not None else (None, None, None)

    for k in range(steps):
        t = k * dt
        q, qd = x[:n], x[n:]
        q_m = q + sd_q * rng.standard_normal(n) if sd_q > 0 else q.copy()
        if noise.velocity == "difference":
            qd_m = np.zeros(n) if q_m_prev is None else (q_m - q_m_prev) / dt
        else:
            qd_m = qd + sd_qd * rng.standard_normal(n) if sd_qd > 0 else qd.copy()
        q_m_prev = q_m
        if controller is not None and ref_q is not None and ref_qd is not None:
            tau = controller(ref_q[k], ref_qd[k], q_m, qd_m, dt, robot)
        else:
            tau = np.zeros(n)
        tau_m = tau + sd_tau * rng.standard_normal(n) if sd_tau > 0 else tau.copy()
        for key, val in (("q", q), ("qd", qd), ("tau", tau), ("tau_d", dist(t, q, qd)),
                         ("q_m", q_m), ("qd_m", qd_m), ("tau_m", tau_m)):
            out[key][k] = val
        if k == steps - 1:
            break

        def f(ts: float, xs: np.ndarray, tau: np.ndarray = tau) -> np.ndarray:
            qs, qds = xs[:n], xs[n:]
            return np.concatenate([qds, robot.forward_dynamics(qs, qds, tau + dist(ts, qs, qds))])

        for j in range(plant_substeps):
            x = rk4_step(f, t + j * hs, x, hs)
        if not np.isfinite(x).all():
            raise ParameterError(f"simulate: the plant diverged at t={t:.4f} s; lower dt or the gains")

    names = robot.joint_names
    samples = JointSamples(t_arr, out["q_m"], out["qd_m"], out["tau_m"], names, out["tau_d"], source=source)
    return SimRun(samples, out["q"], out["qd"], out["tau"], out["tau_d"])
