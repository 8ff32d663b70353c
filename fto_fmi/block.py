"""The FMU-compatible stepping block: the FMI co-simulation life cycle of ``FtoObserver`` in Python.

It reads the same variable table as the FMUs (``fto_fmi/data/fmu_variables.toml``) and runs the same C core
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
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CoreError, ParameterError

#: The variable table, next to the FMU sources in the checkout.
TABLE_PATH = Path(__file__).resolve().parent / "data" / "fmu_variables.toml"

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
        out: list[tuple[int, Variable, int]] = []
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
    return ParameterError(f"{TABLE_PATH.name}: {where}: {what}; fix fto_fmi/data/fmu_variables.toml")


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
    declared: str | None = raw.get("declared_type")
    start = raw.get("start")
    if "start_from" in raw:  # the value of a named scenario (fto_fmi/sim/plant_values.py): one source
        if start is not None:
            raise _fail(where, "give start or start_from, not both")
        start = _scenario_start(where, str(raw["start_from"]), name)
    if start is None:
        raise _fail(where, "needs a start value")
    values = list(start) if isinstance(start, list) else [start] * size
    if len(values) != size:
        raise _fail(where, f"start has {len(values)} values for size {size}")
    if vtype == "Enumeration":
        if declared not in enums:
            raise _fail(where, f"declared_type {declared!r} is not in [enumerations]")
        items = enums[str(declared)]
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
                   declared, enums.get(str(declared), ()) if vtype == "Enumeration" else (), gain)
    for v in var.start:
        problem = check_value(var, v)
        if problem:
            raise _fail(where, f"start value {problem}")
    return var


def _scenario_start(where: str, scenario: str, name: str) -> Any:
    """The start value of parameter ``name`` from scenario ``scenario`` (a list, or a scalar for size 1)."""
    from .sim.plant_values import named_values

    try:
        values = named_values(scenario)[name]
    except (ParameterError, KeyError):
        raise _fail(where, f"start_from {scenario!r}: the scenario has no value for {name!r}") from None
    return values[0] if len(values) == 1 else list(values)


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
        raise ParameterError(f"{path}: not valid TOML ({exc}); fix fto_fmi/data/fmu_variables.toml") from None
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
                              variables, _token(mname, {**mraw, "starts": [v.start for v in variables]}),
                              str(mraw.get("c_model", "")),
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


# ------------------------------------------------------------------------------------------ the block
PHASES = ("instantiated", "initialization mode", "step mode", "terminated", "error")


@dataclass
class BlockState:
    """A saved state of an :class:`ObserverBlock` (what ``get_state`` returns and ``set_state`` takes)."""

    values: dict[str, np.ndarray]
    phase: str
    counters: tuple[int, float, float, bool, float]
    core_state: bytes | None
    config: Any


class ObserverBlock:
    """``FtoObserver`` as a Python object with the FMI 3 co-simulation life cycle and variable names.

    Parameters are given at construction (or set before :meth:`exit_initialization_mode`) by their table
    names, scalars applying to every joint. Errors raise :class:`~fto_fmi.errors.ParameterError` (bad value,
    nothing changed) or :class:`~fto_fmi.errors.CoreError` (wrong phase, or the core failed, which puts the
    block in ``"error"`` like the FMU).
    """

    MODEL = "FtoObserver"

    def __init__(self, **parameters: Any) -> None:
        self.model = load_table().models[self.MODEL]
        self._vars = {v.name: v for v in self.model.variables}
        self._start: dict[str, np.ndarray] = {
            v.name: np.array(v.start, dtype=_DTYPE[v.type]) for v in self.model.variables}
        self.reset()
        self.set(**parameters)

    # ------------------------------------------------------------------ life cycle
    @property
    def phase(self) -> str:
        """One of ``instantiated``, ``initialization mode``, ``step mode``, ``terminated``, ``error``."""
        return self._phase

    @property
    def time(self) -> float:
        """The block's time, s (from the step counter while every step had the same size)."""
        return self._t_now

    def _allowed(self, fn: str, *phases: str) -> None:
        if self._phase not in phases:
            raise CoreError(f"{self.MODEL}.{fn}: not allowed in {self._phase}; see the FMI life cycle "
                            "(instantiate, enter/exit initialization mode, do_step …, terminate)")

    def reset(self) -> None:
        """Back to the instantiated phase with every variable at its start value."""
        self._values = {k: v.copy() for k, v in self._start.items()}
        self._phase = "instantiated"
        self._stream: Any = None
        self._config: Any = None
        self._arm_terms: Any = None  # core.ArmTerms of the configured arm, made on first use
        self._x: Any = None
        self._dirty = True
        self._n_steps, self._t_start, self._h0, self._uniform, self._t_now = 0, 0.0, 0.0, True, 0.0

    def enter_initialization_mode(self, start_time: float = 0.0) -> None:
        """Enter initialisation at ``start_time`` s (parameters and inputs may still be set)."""
        self._allowed("enter_initialization_mode", "instantiated")
        if not math.isfinite(start_time):
            raise ParameterError(f"{self.MODEL}.enter_initialization_mode: start time {start_time} is not finite")
        self._t_start = self._t_now = float(start_time)
        self._phase = "initialization mode"
        self._dirty = True

    def exit_initialization_mode(self) -> None:
        """Check the parameters, build the observer and initialise its state from the inputs set now."""
        self._allowed("exit_initialization_mode", "initialization mode")
        try:
            self._configure_and_start()
        except (CoreError, ParameterError):
            self._phase = "error"
            raise
        self._n_steps, self._uniform, self._t_now = 0, True, self._t_start
        self._phase = "step mode"
        self._dirty = True

    def do_step(self, t: float, h: float) -> None:
        """Advance over [t, t + h] s with the inputs set last held (explicit Euler, ``max_step`` sub-steps)."""
        self._allowed("do_step", "step mode")
        if not (math.isfinite(t) and math.isfinite(h) and h > 0):
            raise ParameterError(f"{self.MODEL}.do_step: need a finite time and a step size > 0 s, "
                                 f"got t = {t} s, h = {h} s")
        if abs(t - self._t_now) > 1e-9 * (1.0 + abs(t)):
            raise ParameterError(f"{self.MODEL}.do_step: communication point t = {t!r} s but the block is at "
                                 f"t = {self._t_now!r} s; step from where the last step ended")
        try:
            self._stream.advance(self._terms(), float(h))
        except CoreError as exc:
            self._phase = "error"
            raise CoreError(f"{self.MODEL}.do_step(t = {t:.9g} s, h = {h:g} s): {exc}") from None
        if self._n_steps == 0:
            self._h0 = float(h)
        elif h != self._h0:
            self._uniform = False
        self._n_steps += 1
        self._t_now = self._t_start + self._n_steps * self._h0 if self._uniform else float(t + h)
        self._dirty = True

    def terminate(self) -> None:
        """End the run; outputs stay readable."""
        self._allowed("terminate", "step mode", "error")
        if self._phase == "step mode" and self._dirty:
            self._outputs()
        self._phase = "terminated"

    # ------------------------------------------------------------------ variables
    def set(self, **values: Any) -> None:
        """Set parameters / inputs by name (arrays: a scalar or one value per joint); checked like the FMU."""
        staged = {name: self._checked(name, value) for name, value in values.items()}
        self._values.update(staged)
        if staged:
            self._dirty = True
            self._x = None  # robot terms of the inputs: recomputed on next use

    def get(self, name: str) -> Any:
        """A variable's value: a float/bool/int for scalars, an array for per-joint variables."""
        var = self._var(name, "get")
        if self._phase == "instantiated":
            raise CoreError(f"{self.MODEL}.get: {name} cannot be read before enter_initialization_mode")
        if var.causality == "output" and self._dirty and self._phase in ("initialization mode", "step mode"):
            if self._phase == "initialization mode":
                self._configure_and_start()
            self._outputs()
        value = self._values[name]
        if var.type == "Enumeration":
            return var.items[int(value[0]) - 1]
        return value.copy() if var.size > 1 else value[0].item()

    def _var(self, name: str, fn: str) -> Variable:
        var = self._vars.get(name)
        if var is None:
            raise ParameterError(f"{self.MODEL}.{fn}: no variable {name!r}; it has {sorted(self._vars)}")
        return var

    def _checked(self, name: str, value: Any) -> np.ndarray:
        var = self._var(name, "set")
        if var.causality == "output":
            raise ParameterError(f"{self.MODEL}.set: {name} is an output and cannot be set")
        ok = self._phase in ("instantiated", "initialization mode") or (
            self._phase == "step mode" and (var.causality == "input" or var.variability == "tunable"))
        if not ok:
            raise CoreError(f"{self.MODEL}.set: {name} ({var.causality}, {var.variability}) cannot be set in "
                            f"{self._phase}")
        if var.type == "Enumeration" and isinstance(value, str):
            if value not in var.items:
                raise ParameterError(f"{self.MODEL}.set: {name} = {value!r} is not one of {list(var.items)}")
            value = var.items.index(value) + 1
        arr = np.asarray(value, dtype=object).reshape(-1)
        if arr.size == 1 and var.size > 1:
            arr = np.repeat(arr, var.size)
        if arr.size != var.size:
            raise ParameterError(f"{self.MODEL}.set: {name} takes {var.size} value(s), got {arr.size}")
        out: np.ndarray = np.empty(var.size, dtype=_DTYPE[var.type])
        for j, item in enumerate(arr):
            if var.type == "Float64" and isinstance(item, (int, np.integer)) and not isinstance(item, bool):
                item = float(item)
            problem = check_value(var, item)
            if problem:
                elem = f"[{j + 1}]" if var.size > 1 else ""
                raise ParameterError(f"{self.MODEL}.set: {name}{elem} = {problem}; value rejected")
            out[j] = item
        return out

    # ------------------------------------------------------------------ state
    def get_state(self) -> BlockState:
        """A copy of the whole block state (values, phase, counters, core state)."""
        core_state = None if self._stream is None else self._stream.get_state()
        return BlockState({k: v.copy() for k, v in self._values.items()}, self._phase,
                          (self._n_steps, self._t_start, self._h0, self._uniform, self._t_now), core_state,
                          copy.deepcopy(self._config))

    def set_state(self, state: BlockState) -> None:
        """Restore a state from :meth:`get_state` of an ``ObserverBlock``."""
        if not isinstance(state, BlockState):
            raise ParameterError(f"{self.MODEL}.set_state: expected a BlockState from get_state, "
                                 f"got {type(state).__name__}")
        self._values = {k: v.copy() for k, v in state.values.items()}
        self._phase = state.phase
        self._n_steps, self._t_start, self._h0, self._uniform, self._t_now = state.counters
        self._config = copy.deepcopy(state.config)
        self._arm_terms = None
        self._x = None
        if state.core_state is None:
            self._stream = None
        else:
            self._stream = self._make_stream(self._config)
            self._stream.set_state(state.core_state)
        self._dirty = True

    # ------------------------------------------------------------------ the maths (core + C arm terms)
    def _scalar(self, name: str) -> float:
        return float(self._values[name][0])

    def observer_spec(self) -> tuple[str, dict[str, Any]]:
        """The observer name and reference parameters (gains by name, alpha) the current values give."""
        from .observers import observer_class

        kind = self._vars["observer"].items[int(self._values["observer"][0]) - 1]
        cls = observer_class(kind)
        names = list(cls.gains)
        params: dict[str, Any] = {}
        for var in self.model.variables:
            if kind in var.gain:
                params[names[var.gain[kind]]] = self._values[var.name].astype(float).tolist()
        if cls.alpha_range is not None:
            params["alpha"] = self._scalar("alpha")
        if len(cls.schemes) > 1:  # GMO and NDOB ignore the scheme, as the FMU does
            params["scheme"] = self._vars["scheme"].items[int(self._values["scheme"][0]) - 1]
        return kind, params

    def _make_stream(self, config: Any) -> Any:
        from . import core
        from .observers import make_observer

        kind, params, max_step, _arm, _friction = config
        return core.Stream(make_observer(kind, self.model.n_joints, **params), max_step or None)

    def _configure_and_start(self) -> None:
        from .robots.base import Friction
        from .robots.planar2 import Planar2Link, Planar2Params

        kind, params = self.observer_spec()
        arm = Planar2Params(*(self._scalar(k) for k in ("l1", "l2", "m1", "m2", "g0")))
        friction = Friction.of(2, self._values["Fc"].tolist(), self._values["Fv"].tolist())
        Planar2Link(arm, friction)  # the same checks as fto_arm_check
        config = (kind, params, self._scalar("max_step"), arm, friction)
        stream = self._make_stream(config)
        self._config = config
        self._arm_terms = None
        self._x = None
        stream.start(self._terms())
        self._stream = stream

    def _terms(self) -> Any:
        """The C arm's robot terms of the current inputs (cached until a value is set)."""
        from . import core

        if self._x is None:
            if self._arm_terms is None:
                _, _, _, arm, friction = self._config
                self._arm_terms = core.ArmTerms(arm, friction)
            self._x = self._arm_terms.row(*(self._values[k] for k in ("q", "qd", "tau")))
        return self._x

    def _outputs(self) -> None:
        x = self._terms()
        est = self._stream.estimate(x)
        kind = self._config[0]
        z = self._stream.states()  # [n_states, 2]: the z rows of the core's state
        # the velocity whose M(q) product is p̂: the velocity family's estimate, NDOB's measured q̇
        vel = z[0] if kind == "FTO_reduced" else z[1] if kind == "FTO_basic" else (
            self._values["qd"] if kind == "NDOB" else None)
        if vel is None:
            p_hat = z[0]
        else:  # M(q) · velocity, summed in the C order
            p_hat = np.array([0.0 + x.M[i, 0] * vel[0] + x.M[i, 1] * vel[1] for i in range(2)])
        self._values["tau_ext"] = est
        self._values["p_hat"] = p_hat
        self._values["collision"] = np.abs(est) > self._values["threshold"]
        self._dirty = False


_DTYPE = {"Float64": np.float64, "Boolean": np.bool_, "Int32": np.int64, "Enumeration": np.int64}
