"""JointSamples: the one in-memory form of a joint-state record, whatever its source.

Arrays (SI units, radians):

- ``t``   [N]    time, s, float64, strictly increasing
- ``q``   [N, n] joint position, rad
- ``qd``  [N, n] joint velocity, rad/s
- ``tau`` [N, n] joint torque (measured or commanded), N·m
- ``tau_ext_ref`` [N, n] optional reference external torque (ground truth), N·m
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np

from .errors import SampleError

FloatArray = np.ndarray

#: ``meta`` key of the observer re-initialisations a source asks for: a list of (t in s, reason), e.g. the
#: arm restarts and gaps the CAN cycle assembler found. :func:`fto_fmi.pipeline.estimate` honours them, as
#: the live listener does.
RESETS_KEY = "resets"


def _as_matrix(name: str, value: object, n_rows: int, source: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1 and n_rows > 0 and arr.shape[0] == n_rows:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n_rows:
        raise SampleError(f"{source}: {name} has shape {arr.shape}, expected ({n_rows}, n_joints)")
    return arr


def all_finite(arr: np.ndarray) -> bool:
    """True if every value of ``arr`` is finite: one pass (a sum of finite values is finite or, when
    huge, overflows to ±Inf — then the values are looked at one by one; NaN and ±Inf always make the sum
    non-finite)."""
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.sum(arr)):
            return True
    return bool(np.isfinite(arr).all())


def _check_finite(name: str, arr: FloatArray, source: str) -> None:
    if all_finite(arr):
        return
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = int(np.argwhere(bad)[0][0])
        raise SampleError(
            f"{source}: {name} has {int(bad.sum())} non-finite value(s), first at sample {idx}; "
            "clean or crop the record"
        )


@dataclass(frozen=True)
class JointSamples:
    """A validated joint-state record: time, positions, velocities, torques and optional truth."""

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    joint_names: tuple[str, ...]
    tau_ext_ref: FloatArray | None = None
    source: str = "<memory>"
    meta: dict[str, object] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        src = self.source
        t = np.asarray(self.t, dtype=np.float64)
        if t.ndim != 1 or t.size == 0:
            raise SampleError(f"{src}: t must be a non-empty 1-D array, got shape {t.shape}")
        _check_finite("t", t, src)
        dt = np.diff(t)
        if dt.size and not dt.min() > 0:
            idx = int(np.argmax(dt <= 0)) + 1
            kind = "duplicate" if dt[idx - 1] == 0 else "decreasing"
            raise SampleError(
                f"{src}: time is not strictly increasing ({kind} timestamp at sample {idx}, "
                f"t={t[idx]:.9f} s after {t[idx - 1]:.9f} s)"
            )
        n_rows = t.shape[0]
        arrays = {}
        for name in ("q", "qd", "tau"):
            arrays[name] = _as_matrix(name, getattr(self, name), n_rows, src)
        n = arrays["q"].shape[1]
        for name, arr in arrays.items():
            if arr.shape[1] != n:
                raise SampleError(f"{src}: {name} has {arr.shape[1]} joints, q has {n}")
            _check_finite(name, arr, src)
        names = tuple(str(s) for s in self.joint_names)
        if len(names) != n:
            raise SampleError(f"{src}: {len(names)} joint names {list(names)} for {n} joints")
        if len(set(names)) != n:
            raise SampleError(f"{src}: duplicate joint names in {list(names)}")
        ref = self.tau_ext_ref
        if ref is not None:
            ref = _as_matrix("tau_ext_ref", ref, n_rows, src)
            if ref.shape[1] != n:
                raise SampleError(f"{src}: tau_ext_ref has {ref.shape[1]} joints, q has {n}")
            _check_finite("tau_ext_ref", ref, src)
        object.__setattr__(self, "t", t)
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "tau_ext_ref", ref)

    # ------------------------------------------------------------------ views
    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Time span t[-1] - t[0], s."""
        return float(self.t[-1] - self.t[0])

    def crop(self, start: float | None = None, end: float | None = None) -> JointSamples:
        """Samples with start <= t <= end (s, same clock as ``t``); an empty result is an error."""
        mask = np.ones(len(self), dtype=bool)
        if start is not None:
            mask &= self.t >= start
        if end is not None:
            mask &= self.t <= end
        if not mask.any():
            raise SampleError(
                f"{self.source}: no samples in [{start}, {end}] s (record spans "
                f"{self.t[0]:.6f} .. {self.t[-1]:.6f} s)"
            )
        return self.take(np.flatnonzero(mask))

    def reset_indices(self) -> np.ndarray:
        """Sample indices (> 0) at which the observers must start afresh (from ``meta[RESETS_KEY]``)."""
        resets = cast(Sequence[tuple[float, str]], self.meta.get(RESETS_KEY) or [])
        times = np.array([float(r[0]) for r in resets], dtype=np.float64)
        idx = np.searchsorted(self.t, times)
        keep = (idx > 0) & (idx < len(self))
        keep[keep] &= self.t[idx[keep]] == times[keep]
        return np.unique(idx[keep])

    def take(self, index: np.ndarray | slice) -> JointSamples:
        """Samples at ``index`` (a slice or integer array along time)."""
        ref = None if self.tau_ext_ref is None else self.tau_ext_ref[index]
        fields: dict[str, Any] = {"t": self.t[index], "q": self.q[index], "qd": self.qd[index], "tau": self.tau[index],
                  "tau_ext_ref": ref}
        if isinstance(index, slice) and (index.step is None or index.step > 0) and fields["t"].size:
            return self._derived(**fields)  # a forward slice of checked rows: nothing new to check
        return replace(self, **fields)

    def with_meta(self, meta: dict[str, object]) -> JointSamples:
        """The same samples (the same arrays, not checked again) with ``meta`` instead."""
        return self._derived(meta=meta)

    def _derived(self, **changes: object) -> JointSamples:
        """A copy with ``changes`` whose arrays need no new checks: forward slices or column selections
        of this record's checked arrays, or only other metadata (``dataclasses.replace`` would run every
        check of ``__post_init__`` again, with the same result)."""
        new = object.__new__(JointSamples)
        for name in ("t", "q", "qd", "tau", "joint_names", "tau_ext_ref", "source", "meta"):
            object.__setattr__(new, name, changes[name] if name in changes else getattr(self, name))
        return new

    def reorder(self, names: Sequence[str]) -> JointSamples:
        """The same samples with joints in the order ``names`` (every name must be present)."""
        names = tuple(names)
        missing = [nm for nm in names if nm not in self.joint_names]
        if missing:
            raise SampleError(
                f"{self.source}: joints {missing} not in the record; record has {list(self.joint_names)}, "
                f"expected {list(names)}"
            )
        if names == self.joint_names:
            return self
        idx = [self.joint_names.index(nm) for nm in names]
        ref = None if self.tau_ext_ref is None else self.tau_ext_ref[:, idx]
        return replace(self, q=self.q[:, idx], qd=self.qd[:, idx], tau=self.tau[:, idx],
                       tau_ext_ref=ref, joint_names=names)
