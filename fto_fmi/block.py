"""The FMU-compatible stepping block: the FMI co-simulation life cycle of ``FtoObserver`` in Python.

It reads the same variable table as the FMUs (``fmu/variables.toml``) and runs the same C core
(:mod:`fto_fmi.core`), so a Python master or script can use the observer exactly as it would use the FMU:

    blk = ObserverBlock(observer="FTO", alpha=0.9)          # instantiate with parameters (FMI 3 names)
    blk.enter_initialization_mode(); blk.set(q=q0, qd=qd0, tau=tau0); blk.exit_initialization_mode()
    for k ...:
        blk.set(q=q_k, qd=qd_k, tau=tau_k)                  # inputs at t_k, held over the step
        blk.do_step(t_k, h)                                  # state advanced to t_k + h
        blk.get("tau_ext")                                   # estimate at t_k + h (N·m)

Semantics are those of the FMU (and of :mod:`fto_fmi.observers.discrete`): outputs are computed from the
state and the inputs set last (direct feed-through for GMO, the velocity family and ``p_hat``); the state is
initialised at :meth:`exit_initialization_mode` from the inputs set then. Units: q rad, qd rad/s, τ N·m,
p N·m·s, t and h s.

The first half of this module is the variable table itself (:func:`load_table`), which
``tools/gen_fmu_sources.py`` also uses to generate the model descriptions and the C headers.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tomllib
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CoreError, ParameterError

#: The variable table, next to the FMU sources in the checkout.
TABLE_PATH = Path(__file__).resolve().parents[1] / "fmu" / "variables.toml"

TYPES = ("Float64", "Boolean", "Int32", "Enumeration")
CAUSALITIES = ("parameter", "input", "output")
VARIABILITIES = ("fixed", "tunable", "continuous", "discrete")


# ------------------------------------------------------------------------------------------ variable table
@dataclass(frozen=True)
class Variable:
    """One FMU variable (an array of ``size`` elements when size > 1)."""

    name: str
    type: str
    causality: str
    variability: str
    size: int
    start: tuple[Any, ...]
    description: str
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    positive: bool = False
    declared_type: str | None = None
    items: tuple[str, ...] = ()   #: enumeration item names, values 1, 2, …
    gain: Mapping[str, int] = field(default_factory=dict)

    def fmi2_names(self) -> list[str]:
        """FMI 2 scalar names: ``name`` or ``name[1]`` … ``name[size]``."""
        return [self.name] if self.size == 1 else [f"{self.name}[{i + 1}]" for i in range(self.size)]


@dataclass(frozen=True)
class Model:
    """One FMU: its variables in table order, with FMI 3 value references 1, 2, … (0 is ``time``)."""

    name: str
    description: str
    n_joints: int
    variables: tuple[Variable, ...]
    token: str
    c_model: str = ""                       #: per-model C file stem in fmu/src
    c_sources: tuple[str, ...] = ()         #: shared C files it links (besides the FMI glue)
    default_experiment: Mapping[str, float] = field(default_factory=dict)   #: start, stop, step (s)

    def var(self, name: str) -> Variable:
        """The variable called ``name``; an unknown name is an error listing the known ones."""
        for v in self.variables:
            if v.name == name:
                return v
        raise ParameterError(f"{self.name}: no variable {name!r}; it has {[v.name for v in self.variables]}")

    def fmi3_vr(self, name: str) -> int:
        """FMI 3 value reference of a variable."""
        return 1 + [v.name for v in self.variables].index(self.var(name).name)

    def fmi2_vrs(self) -> list[tuple[int, Variable, int]]:
        """FMI 2 value references: (vr, variable, element) for every scalar, vr from 1 in table order."""
        out = []
        vr = 1
        for v in self.variables:
            for e in range(v.size):
                out.append((vr, v, e))
                vr += 1
        return out


@dataclass(frozen=True)
class Table:
    """The whole table: units, enumerations and models."""

    units: Mapping[str, Mapping[str, int]]
    enumerations: Mapping[str, tuple[str, ...]]
    enumeration_docs: Mapping[str, str]
    models: Mapping[str, Model]


def _fail(where: str, what: str) -> ParameterError:
    return ParameterError(f"{TABLE_PATH.name}: {where}: {what}; fix fmu/variables.toml")


def _variable(model: str, raw: Mapping[str, Any], units: Mapping[str, Any],
              enums: Mapping[str, tuple[str, ...]]) -> Variable:
    name = str(raw.get("name", ""))
    where = f"{model}.{name or '?'}"
    if not name.isidentifier():
        raise _fail(where, f"bad name {name!r}")
    vtype = raw.get("type")
    if vtype not in TYPES:
        raise _fail(where, f"type {vtype!r} is not one of {TYPES}")
    causality = raw.get("causality")
    if causality not in CAUSALITIES:
        raise _fail(where, f"causality {causality!r} is not one of {CAUSALITIES}")
    default_var = "fixed" if causality == "parameter" else ("continuous" if vtype == "Float64" else "discrete")
    variability = raw.get("variability", default_var)
    if variability not in VARIABILITIES:
        raise _fail(where, f"variability {variability!r} is not one of {VARIABILITIES}")
    size = int(raw.get("size", 1))
    if size < 1:
        raise _fail(where, f"size must be >= 1, got {size}")
    unit = raw.get("unit")
    if vtype == "Float64" and unit not in units:
        raise _fail(where, f"unit {unit!r} is missing or not in [units]")
    if vtype != "Float64" and unit is not None:
        raise _fail(where, "only Float64 variables carry a unit")
    declared = raw.get("declared_type")
    start = raw.get("start")
    if start is None:
        raise _fail(where, "needs a start value")
    values = list(start) if isinstance(start, list) else [start] * size
    if len(values) != size:
        raise _fail(where, f"start has {len(values)} values for size {size}")
    if vtype == "Enumeration":
        if declared not in enums:
            raise _fail(where, f"declared_type {declared!r} is not in [enumerations]")
        items = enums[declared]
        if any(v not in items for v in values):
            raise _fail(where, f"start {values} not among {items}")
        values = [items.index(v) + 1 for v in values]  # FMI enumeration values are 1-based
    elif vtype == "Boolean":
        values = [bool(v) for v in values]
    elif vtype == "Int32":
        values = [int(v) for v in values]
    else:
        values = [float(v) for v in values]
    gain = dict(raw.get("gain", {}))
    var = Variable(name, vtype, causality, variability, size, tuple(values), str(raw.get("description", "")),
                   unit, None if raw.get("min") is None else float(raw["min"]),
                   None if raw.get("max") is None else float(raw["max"]), bool(raw.get("positive", False)),
                   declared, enums.get(declared, ()) if vtype == "Enumeration" else (), gain)
    for v in var.start:
        problem = check_value(var, v)
        if problem:
            raise _fail(where, f"start value {problem}")
    return var


def _token(name: str, raw: Mapping[str, Any]) -> str:
    digest = hashlib.sha256(repr((name, raw)).encode()).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16], version=5)) + "}"


@lru_cache(maxsize=4)
def load_table(path: Path = TABLE_PATH) -> Table:
    """Parse and check the variable table (cached); a malformed table is a :class:`ParameterError`."""
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CoreError(f"the FMU variable table {path} is missing; fto_fmi.block needs a source checkout "
                        "(pip install -e .)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc}); fix fmu/variables.toml") from None
    units = {str(k): dict(v) for k, v in raw.get("units", {}).items()}
    enums = {str(k): tuple(v["items"]) for k, v in raw.get("enumerations", {}).items()}
    enum_docs = {str(k): str(v.get("description", "")) for k, v in raw.get("enumerations", {}).items()}
    models: dict[str, Model] = {}
    for mname, mraw in raw.get("models", {}).items():
        variables = tuple(_variable(mname, v, units, enums) for v in mraw.get("variables", []))
        names = [v.name for v in variables]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup or "time" in names:
            raise _fail(mname, f"duplicate or reserved variable names {dup or ['time']}")
        models[mname] = Model(mname, str(mraw.get("description", "")), int(mraw.get("n_joints", 2)),
                              variables, _token(mname, mraw), str(mraw.get("c_model", "")),
                              tuple(mraw.get("c_sources", ())), dict(mraw.get("default_experiment", {})))
    return Table(units, enums, enum_docs, models)


def check_value(var: Variable, value: Any) -> str | None:
    """Why ``value`` is not acceptable for ``var`` (None if it is): type, finiteness, bounds."""
    if var.type == "Float64":
        try:
            x = float(value)
        except (TypeError, ValueError):
            return f"{value!r} is not a number"
        if not math.isfinite(x):
            return f"{x} is not finite"
        if var.positive and not x > 0:
            return f"{x} must be > 0"
    elif var.type == "Boolean":
        if not isinstance(value, (bool, np.bool_)):
            return f"{value!r} is not a Boolean"
        return None
    else:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            return f"{value!r} is not an integer"
        x = float(value)
        if var.type == "Enumeration":
            n = len(var.items)
            return None if 1 <= x <= n else f"{value} is not an item value 1..{n} of {var.declared_type}"
        if var.type == "Int32" and not -2**31 <= x < 2**31:
            return f"{value} does not fit in Int32"
    if var.min is not None and x < var.min:
        return f"{x:g} is below the minimum {var.min:g}"
    if var.max is not None and x > var.max:
        return f"{x:g} is above the maximum {var.max:g}"
    return None
