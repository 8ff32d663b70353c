"""Robot parameter file (TOML): per-joint friction and motor data the URDF does not carry.

Example (every key optional; ``[defaults]`` applies to joints not listed under ``[joints.<name>]``)::

    effort = "torque"          # what the log's effort column is: "torque" (N·m) or "current" (A)

    [defaults]
    fc = 0.0                   # Coulomb friction, N·m
    fv = 0.0                   # viscous friction, N·m·s/rad
    torque_constant = 1.0      # motor torque constant k_t, N·m/A (motor side)
    gear_ratio = 1.0           # motor turns per joint turn (N >= 1 for a reducer)

    [joints.panda_joint1]
    fc = 0.8
    fv = 0.3

With ``effort = "current"`` the joint torque is ``τ = k_t · N · i`` (i in A, τ in N·m at the joint).
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import ParameterError
from ..samples import JointSamples
from .base import Friction

Effort = Literal["torque", "current"]

#: Per-joint keys of the file, with their defaults and units.
JOINT_KEYS: dict[str, tuple[float, str]] = {
    "fc": (0.0, "N·m"),
    "fv": (0.0, "N·m·s/rad"),
    "torque_constant": (1.0, "N·m/A"),
    "gear_ratio": (1.0, "1"),
}
TOP_KEYS = ("effort", "defaults", "joints")


@dataclass(frozen=True)
class JointParams:
    """One joint's friction (fc N·m, fv N·m·s/rad) and motor data (torque_constant N·m/A, gear_ratio)."""

    fc: float = 0.0
    fv: float = 0.0
    torque_constant: float = 1.0
    gear_ratio: float = 1.0


@dataclass(frozen=True)
class RobotParams:
    """The content of a robot parameter file: what the effort is, defaults, and per-joint overrides."""

    effort: Effort = "torque"
    defaults: JointParams = JointParams()
    joints: Mapping[str, JointParams] = field(default_factory=dict)
    source: str = "<defaults>"

    def for_joint(self, name: str) -> JointParams:
        """The parameters of joint ``name`` (its own table, else the defaults)."""
        return self.joints.get(name, self.defaults)

    def check_names(self, joint_names: Sequence[str]) -> None:
        """Every joint named in the file must be one of ``joint_names`` (the robot's); else an error naming
        both lists."""
        unknown = [nm for nm in self.joints if nm not in joint_names]
        if unknown:
            raise ParameterError(
                f"{self.source}: joints {unknown} are not joints of the robot; file names "
                f"{list(self.joints)}, robot has {list(joint_names)}; fix the [joints.<name>] tables"
            )

    def friction(self, joint_names: Sequence[str]) -> Friction:
        """Coulomb + viscous friction for the joints ``joint_names`` (in that order)."""
        self.check_names(joint_names)
        rows = [self.for_joint(nm) for nm in joint_names]
        return Friction.of(len(rows), [r.fc for r in rows], [r.fv for r in rows])

    def torque_per_amp(self, joint_names: Sequence[str]) -> np.ndarray:
        """k_t · N per joint (N·m/A at the joint), in the order ``joint_names``."""
        self.check_names(joint_names)
        return np.array(
            [self.for_joint(nm).torque_constant * self.for_joint(nm).gear_ratio for nm in joint_names]
        )

    def effort_to_torque(self, samples: JointSamples) -> JointSamples:
        """The samples with their effort in N·m: unchanged for ``effort = "torque"``, else ``τ = k_t N i``."""
        if self.effort == "torque":
            return samples
        scale = self.torque_per_amp(samples.joint_names)
        meta = dict(samples.meta)
        meta["effort_converted"] = {
            "from": "current",
            "torque_per_amp": scale.tolist(),
            "params": self.source,
        }
        return replace(samples, tau=current_to_torque(samples.tau, scale), meta=meta)


def current_to_torque(current: np.ndarray, torque_per_amp: np.ndarray) -> np.ndarray:
    """Joint torque (N·m) from motor current (A) [..., n] and k_t·N per joint (N·m/A) [n]."""
    return np.asarray(current, dtype=float) * np.asarray(torque_per_amp, dtype=float)


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{where} must be finite, got {value!r}")
    return float(value)


def _joint_params(table: object, base: JointParams, where: str) -> JointParams:
    if not isinstance(table, Mapping):
        raise ParameterError(f"{where} must be a table of {sorted(JOINT_KEYS)}, got {table!r}")
    unknown = sorted(set(table) - set(JOINT_KEYS))
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(JOINT_KEYS)}")
    values = {key: _number(table[key], f"{where}.{key}") for key in table}
    for key in ("fc", "fv"):
        if values.get(key, 0.0) < 0:
            raise ParameterError(f"{where}.{key} must be >= 0 {JOINT_KEYS[key][1]}, got {values[key]}")
    for key in ("torque_constant", "gear_ratio"):
        if key in values and values[key] <= 0:
            raise ParameterError(f"{where}.{key} must be > 0 {JOINT_KEYS[key][1]}, got {values[key]}")
    return replace(base, **values)


def params_from_mapping(data: Mapping[str, object], source: str = "<mapping>") -> RobotParams:
    """Validate a parsed parameter file; every error names ``source`` and the offending key."""
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ParameterError(
            f"{source}: unknown key(s) {unknown}; allowed top-level keys are {list(TOP_KEYS)}"
        )
    effort = data.get("effort", "torque")
    if effort not in ("torque", "current"):
        raise ParameterError(f'{source}: effort must be "torque" or "current", got {effort!r}')
    defaults = _joint_params(data.get("defaults", {}), JointParams(), f"{source}: [defaults]")
    joints_table = data.get("joints", {})
    if not isinstance(joints_table, Mapping):
        raise ParameterError(f"{source}: [joints] must hold one [joints.<name>] table per joint")
    joints = {
        str(name): _joint_params(tbl, defaults, f"{source}: [joints.{name}]")
        for name, tbl in joints_table.items()
    }
    return RobotParams(effort, defaults, joints, source)  # type: ignore[arg-type]


def load_params(path: str | os.PathLike[str]) -> RobotParams:
    """Read and validate a robot parameter file (TOML)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(
            f"{p}: cannot read robot parameter file ({exc.strerror}); check the path"
        ) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(
            f"{p}: not valid TOML ({exc}); see fto_fmi.robots.params for the format"
        ) from exc
    return params_from_mapping(data, str(p))
