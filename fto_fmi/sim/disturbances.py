"""External-torque profiles τ_d(t, q, q̇) in N·m, one joint each, summed by :class:`Disturbances`.

Every profile is a frozen dataclass, so a scenario's disturbances print and serialise as plain data. The
maths of the profiles the 2-link C plant knows (step, ramp, sine, half-sine impulse, contact) is written once,
in C (``fto_profiles_eval`` of ``fmu/src/fto_arm.c``): ``value`` evaluates them there, so the Python plant,
the C plant and the FMU share one implementation; :func:`half_sine` is the one collision pulse shape.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ParameterError

#: C profile kinds (fto_profile_kind of fmu/src/fto_arm.h).
KIND_STEP, KIND_RAMP, KIND_SINE, KIND_IMPULSE, KIND_CONTACT = 1, 2, 3, 4, 5

#: One C profile: (kind, joint, amplitude, start, end, freq, drop), the fields of ``fto_profile``.
CFields = tuple[int, int, float, float, float, float, int]


def _eval_c(fields: Sequence[CFields], n: int, t: np.ndarray, q: np.ndarray | None,
            qd: np.ndarray | None) -> np.ndarray:
    """τ_d [..., n] (N·m) of C profiles at t [...] s and q, q̇ [..., n] (broadcast)."""
    from .c_plant import evaluate_profiles

    return evaluate_profiles(fields, n, t, q, qd)


def half_sine(t: float | np.ndarray, onset: float, width: float) -> np.ndarray:
    """The collision pulse shape: sin(π (t − onset)/width) on [onset, onset + width) s, else 0 (unitless)."""
    if not width > 0:
        raise ParameterError(f"half-sine pulse: width must be > 0 s, got {width}")
    t_arr = np.asarray(t, dtype=float)
    return _eval_c([(KIND_IMPULSE, 0, 1.0, float(onset), np.inf, float(width), 0)], 1, t_arr, None, None)[..., 0]


class _CProfile:
    """A profile whose maths is the C plant's: ``value`` on one joint."""

    joint: int

    def c_fields(self) -> CFields:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ_d on ``joint`` (N·m) at t [...] s and the arm's state q, q̇ [..., n] (rad, rad/s)."""
        t_arr, q_arr, qd_arr = (np.asarray(x, dtype=float) for x in (t, q, qd))
        if q_arr.ndim == 0 or q_arr.shape[-1] <= self.joint:
            raise ParameterError(f"{self}: needs the state of joint {self.joint} (q [..., n]), got shape "
                                 f"{q_arr.shape}")
        shape = np.broadcast_shapes(t_arr.shape + q_arr.shape[-1:], q_arr.shape, qd_arr.shape)
        out = _eval_c([self.c_fields()], shape[-1], np.broadcast_to(t_arr, shape[:-1]),
                      np.broadcast_to(q_arr, shape), np.broadcast_to(qd_arr, shape))
        return out[..., self.joint]


@dataclass(frozen=True)
class Step(_CProfile):
    """``amplitude`` N·m on ``joint`` for start <= t < end (s)."""

    joint: int
    amplitude: float
    start: float
    end: float = np.inf

    def c_fields(self) -> CFields:
        return (KIND_STEP, self.joint, self.amplitude, self.start, self.end, 0.0, 0)


@dataclass(frozen=True)
class Ramp(_CProfile):
    """Linear rise 0 → ``amplitude`` N·m over [start, end] s, then held (or back to 0 if ``drop``)."""

    joint: int
    amplitude: float
    start: float
    end: float
    drop: bool = False

    def c_fields(self) -> CFields:
        return (KIND_RAMP, self.joint, self.amplitude, self.start, self.end, 0.0, int(self.drop))


@dataclass(frozen=True)
class Sine(_CProfile):
    """``amplitude`` sin(2π f (t − start)) N·m on ``joint`` for start <= t < end."""

    joint: int
    amplitude: float
    frequency: float
    start: float = 0.0
    end: float = np.inf

    def c_fields(self) -> CFields:
        return (KIND_SINE, self.joint, self.amplitude, self.start, self.end, self.frequency, 0)


@dataclass(frozen=True)
class CollisionImpulse(_CProfile):
    """A collision: half-sine pulse (:func:`half_sine`) of ``peak`` N·m lasting ``width`` s from ``onset`` s."""

    joint: int
    peak: float
    onset: float
    width: float = 0.05

    def __post_init__(self) -> None:
        if not (self.width > 0 and np.isfinite(self.onset)):
            raise ParameterError(f"collision on joint {self.joint}: needs a width > 0 s and a finite onset, "
                                 f"got {self.width}, {self.onset}")

    def c_fields(self) -> CFields:
        return (KIND_IMPULSE, self.joint, self.peak, self.onset, np.inf, self.width, 0)


@dataclass(frozen=True)
class Contact(_CProfile):
    """A soft obstacle that ``joint`` meets at ``position`` rad (beyond it if ``above``, else below): while
    the joint penetrates it by d > 0 rad it pushes back with max(0, ``stiffness`` d + ``damping`` ḋ) N·m
    (stiffness N·m/rad, damping N·m·s/rad); a contact force that depends on the motion, so an arm that stops
    or backs off feels it fall."""

    joint: int
    position: float
    stiffness: float
    damping: float = 0.0
    above: bool = True

    def __post_init__(self) -> None:
        if not (self.stiffness > 0 and self.damping >= 0 and np.isfinite(self.position)
                and np.isfinite(self.stiffness) and np.isfinite(self.damping)):
            raise ParameterError(f"contact on joint {self.joint}: needs stiffness > 0 N.m/rad, damping >= 0 "
                                 f"N.m.s/rad and a finite position, got {self.stiffness}, {self.damping}, "
                                 f"{self.position}")

    def c_fields(self) -> CFields:
        return (KIND_CONTACT, self.joint, self.stiffness, self.position, np.inf, self.damping,
                0 if self.above else 1)


@dataclass(frozen=True)
class PayloadChange:
    """A payload picked up at ``start`` s: the static load ``−G_extra(q)`` it adds on every joint.

    ``gravity_delta`` maps q [..., n] to the extra gravity torque (N·m) of the payload; the profile
    acts on all joints (``joint`` = -1). The payload's inertia is not modelled (quasi-static).
    """

    gravity_delta: object
    start: float
    joint: int = -1

    def value(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        load = -np.asarray(self.gravity_delta(q))  # type: ignore[operator]
        return np.where((np.asarray(t) >= self.start)[..., None], load, 0.0)


Profile = Step | Ramp | Sine | CollisionImpulse | Contact | PayloadChange


class Disturbances:
    """The sum of profiles on an n-joint arm: ``τ_d(t, q, q̇)`` → [..., n] N·m."""

    def __init__(self, n: int, profiles: Sequence[Profile] = ()) -> None:
        self.n = n
        self.profiles = tuple(profiles)
        for prof in self.profiles:
            if prof.joint != -1 and not 0 <= prof.joint < n:
                raise ParameterError(f"disturbance {prof} acts on joint {prof.joint}, arm has {n} joints")
        self._c_fields = tuple(p.c_fields() for p in self.profiles if isinstance(p, _CProfile))
        self._instant: object = None  # the C profiles' one-instant evaluator, made on first use

    def __call__(self, t: float | np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """τ_d (N·m) at t (s) and the state q, q̇ [..., n] (rad, rad/s), shape [..., n]."""
        t_arr = np.asarray(t, dtype=float)
        c_fields = self._c_fields
        if t_arr.ndim == 0 and np.shape(q) == np.shape(qd) == (self.n,):  # one instant (the plant's stages)
            shape: tuple[int, ...] = (self.n,)
            out = self._at_instant(float(t_arr), q, qd) if c_fields else np.zeros(shape)
        else:
            shape = np.broadcast_shapes(t_arr.shape + (self.n,), np.shape(q), np.shape(qd))
            out = (_eval_c(c_fields, self.n, np.broadcast_to(t_arr, shape[:-1]), np.broadcast_to(q, shape),
                           np.broadcast_to(qd, shape)) if c_fields else np.zeros(shape))
        for prof in self.profiles:  # the C profiles were all in the one call above
            if isinstance(prof, _CProfile):
                continue
            if prof.joint == -1:
                out += prof.value(t_arr, q, qd)
            else:
                out[..., prof.joint] += prof.value(t_arr, q, qd)
        return out

    def _at_instant(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The C profiles' τ_d [n] (N·m) at one instant, on the buffers of one evaluator (same C call)."""
        if self._instant is None:
            from .c_plant import InstantProfiles

            self._instant = InstantProfiles(self._c_fields, self.n)
        return self._instant(t, q, qd)  # type: ignore[operator]

    def c_fields(self) -> list[CFields]:
        """The profiles as C ``fto_profile`` fields (every profile must be one the C plant knows)."""
        out = []
        for prof in self.profiles:
            if not isinstance(prof, _CProfile):
                raise ParameterError(f"the C plant has no {type(prof).__name__} disturbance; use Step, Ramp, "
                                     "Sine, CollisionImpulse or Contact")
            out.append(prof.c_fields())
        return out

    def describe(self) -> list[dict[str, object]]:
        """The profiles as JSON-ready dicts."""
        out = []
        for prof in self.profiles:
            d: dict[str, object] = {"kind": type(prof).__name__}
            for key, value in asdict(prof).items():
                if callable(value):
                    value = repr(value)
                elif isinstance(value, float) and not np.isfinite(value):
                    value = None  # open-ended window
                d[key] = value
            out.append(d)
        return out
