"""Helpers of the FMU tests: the four FMUs built once per session, and a small master on fmpy's low-level API.

``built_fmus()`` reuses ``fmu/dist`` when it is up to date with the sources (``make fmu`` builds it),
otherwise builds once per test run into the run's shared folder; ``robot_fmus()`` builds the Panda's four
(FtoObserver_panda, Arm_panda) once for all pytest-xdist workers and keeps them for later runs while the
sources stay the same (:mod:`run_cache`). :class:`Slave` drives one FMU instance by the variable table's
names (FMI 3 names; for FMI 2 the element scalars ``q[1]`` … are mapped), collecting log messages.
"""

from __future__ import annotations

import atexit
import ctypes
import importlib.util
import shutil
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from run_cache import built_once, made_once

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("FtoObserver", "TwoLinkArm")
VERSIONS = (2, 3)
ROBOT = "panda"
ROBOT_MODELS = (f"FtoObserver_{ROBOT}", f"Arm_{ROBOT}")


def load_tool(name: str) -> Any:
    """A module of tools/ loaded by path."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


@lru_cache(maxsize=1)
def built_fmus() -> dict[tuple[str, int], Path]:
    """(model, FMI version) → .fmu path, built at most once per test run."""
    build = load_tool("build_fmu")
    out = build.DIST if build.up_to_date(build.DIST) else made_once("fmus", build.build)
    return {(m, v): out / build.fmu_name(m, v) for m in MODELS for v in VERSIONS}


@lru_cache(maxsize=1)
def robot_models() -> dict[str, Any]:
    """The variable tables (fto_fmi.block.Model) of the Panda's FtoObserver_panda and Arm_panda, as
    tools/build_robot_fmu.py makes them (nothing is built)."""
    from fto_fmi.robots.presets import load_preset
    from fto_fmi.sim.nlink import robot_scenario

    tool = load_tool("build_robot_fmu")
    robot = load_preset(ROBOT)
    models = (tool.observer_model(robot.tables, ROBOT), tool.arm_model(robot.tables, ROBOT,
                                                                       robot_scenario(ROBOT, robot)))
    return {m.name: m for m in models}


@lru_cache(maxsize=1)
def robot_fmus() -> dict[tuple[str, int], Path]:
    """(FtoObserver_panda | Arm_panda, FMI version) → .fmu path, built through the CLI as a user builds them
    (``fto-fmi fmu build --robot panda --out DIR``), once for as long as the sources stay the same
    (:func:`run_cache.built_once`)."""
    from fto_fmi.cli import main

    def build(d: Path) -> None:
        assert main(["fmu", "build", "--robot", ROBOT, "--out", str(d)]) == 0

    d = built_once(f"robot-fmus-{ROBOT}", ["fmu", "build", "--robot", ROBOT], build)
    return {(m, v): d / f"{m}-fmi{v}.fmu" for m in ROBOT_MODELS for v in VERSIONS}


def fmu_path(model: str, version: int) -> Path:
    """The .fmu of a planar model (built_fmus) or of the Panda (robot_fmus)."""
    return robot_fmus()[(model, version)] if model in ROBOT_MODELS else built_fmus()[(model, version)]


def model_table(model: str) -> Any:
    """The variable table (fto_fmi.block.Model) of a planar or a Panda model."""
    from fto_fmi.block import load_table

    return robot_models()[model] if model in ROBOT_MODELS else load_table().models[model]


@lru_cache(maxsize=16)
def unzipped_path(path: Path) -> tuple[Path, Any]:
    """The extracted directory of the .fmu at ``path`` and its fmpy model description (cached)."""
    from fmpy import extract, read_model_description

    d = Path(extract(str(path)))
    atexit.register(shutil.rmtree, d, True)
    return d, read_model_description(str(path))


def unzipped(model: str, version: int) -> tuple[Path, Any]:
    """The extracted FMU directory of a model and its fmpy model description (cached)."""
    return unzipped_path(fmu_path(model, version))


_FMI2_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Enumeration"}


def variables_of(md: Any, version: int) -> dict[str, tuple[str, list[int]]]:
    """name → (table type, value references) from a model description: FMI 3 one reference per variable
    (repeated per element), FMI 2 one per element ``name[1]`` … in element order."""
    out: dict[str, tuple[str, list[int]]] = {}
    for v in md.modelVariables:
        if version == 3:
            size = int(np.prod([int(d.start) for d in v.dimensions])) if v.dimensions else 1
            out[v.name] = (v.type, [v.valueReference] * size)
        else:
            base = v.name.split("[", 1)[0]
            vtype = _FMI2_TYPES[v.type]
            if v.type == "Integer" and v.declaredType is not None:
                vtype = "Enumeration"
            out.setdefault(base, (vtype, []))[1].append(v.valueReference)
    return out


class Slave:
    """One instance of an FMU on fmpy's low-level API, addressed by table names."""

    def __init__(self, model: str, version: int, name: str = "inst", path: Path | None = None) -> None:
        """``path``: this .fmu of the model instead of the session's build (e.g. a sanitizer build)."""
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        self.model_name, self.version = model, version
        directory, md = unzipped(model, version) if path is None else unzipped_path(Path(path))
        self.md = md
        self.messages: list[tuple[int, str]] = []
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(guid=md.guid if version == 2 else md.instantiationToken, unzipDirectory=str(directory),
                       modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.vars = variables_of(md, version)
        self._acc: dict[str, tuple[Any, Any, list[int]]] = {}

    @property
    def table(self) -> Any:
        """The model's variable table (fto_fmi.block.Model)."""
        return model_table(self.model_name)

    def size(self, name: str) -> int:
        """Number of elements of variable ``name``."""
        return len(self.vars[name][1])

    # ------------------------------------------------------------------ logging
    def _log3(self, env: Any, status: int, category: bytes, message: bytes) -> None:
        self.messages.append((int(status), message.decode("utf-8", "replace")))

    def _log2(self, env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
        self.messages.append((int(status), message.decode("utf-8", "replace")))

    def instantiate(self, logging_on: bool = False) -> Slave:
        """Instantiate with a logger that records (status, message) in ``messages``."""
        if self.version == 3:
            from fmpy.fmi3 import fmi3LogMessageCallback  # noqa: F401

            self.fmu.instantiate(loggingOn=logging_on, logMessage=self._log3)
        else:
            from fmpy.fmi2 import (  # type: ignore[attr-defined]
                calloc,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
                free,
            )
            from fmpy.logging import addLoggerProxy

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(cb))
            self._callbacks = cb
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        return self

    def errors(self) -> list[str]:
        """Messages logged with status error or worse."""
        return [m for s, m in self.messages if s >= 3]

    # ------------------------------------------------------------------ life cycle
    def enter_initialization(self, start_time: float = 0.0) -> None:
        """Enter initialisation mode at ``start_time`` (FMI 2: setupExperiment first)."""
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)

    def initialize(self, start_time: float = 0.0, **values: Any) -> None:
        """Enter initialisation, set ``values`` (parameters and inputs by name), exit initialisation."""
        self.enter_initialization(start_time)
        self.set(**values)
        self.fmu.exitInitializationMode()

    def do_step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()

    # ------------------------------------------------------------------ variables
    def _accessors(self, name: str) -> tuple[Any, Any, list[int]]:
        """(setter, getter, value references of the call) of variable ``name``, looked up once per name."""
        acc = self._acc.get(name)
        if acc is None:
            vtype, vrs = self.vars[name]
            f = self.fmu
            if self.version == 3:
                setter, getter = {"Float64": (f.setFloat64, f.getFloat64), "Boolean": (f.setBoolean, f.getBoolean),
                                  "Int32": (f.setInt32, f.getInt32), "Enumeration": (f.setInt64, f.getInt64)}[vtype]
                acc = self._acc[name] = (setter, getter, vrs[:1])
            else:
                setter, getter = {"Float64": (f.setReal, f.getReal), "Boolean": (f.setBoolean, f.getBoolean),
                                  "Int32": (f.setInteger, f.getInteger),
                                  "Enumeration": (f.setInteger, f.getInteger)}[vtype]
                acc = self._acc[name] = (setter, getter, vrs)
        return acc

    def set(self, **values: Any) -> None:
        """Set variables by name (a scalar fills an array; an enumeration also by item name)."""
        for name, value in values.items():
            setter, _, call_vrs = self._accessors(name)
            size = len(self.vars[name][1])
            if isinstance(value, str):  # an enumeration item
                value = self.table.var(name).items.index(value) + 1
            arr = np.asarray(value)
            if arr.shape == (size,):
                vals = arr.tolist()
            elif arr.ndim == 0:
                vals = [arr.item()] * size
            else:
                vals = np.broadcast_to(arr, (size,)).tolist()
            setter(call_vrs, vals)

    def get(self, name: str) -> np.ndarray:
        """A variable's values as an array of its size."""
        _, getter, call_vrs = self._accessors(name)
        if self.version == 3:
            return np.array(getter(call_vrs, nValues=len(self.vars[name][1])))
        return np.array(getter(call_vrs))

    # ------------------------------------------------------------------ state
    def get_state(self) -> Any:
        return self.fmu.getFMUstate() if self.version == 2 else self.fmu.getFMUState()

    def set_state(self, state: Any) -> None:
        (self.fmu.setFMUstate if self.version == 2 else self.fmu.setFMUState)(state)

    def free_state(self, state: Any) -> None:
        (self.fmu.freeFMUstate if self.version == 2 else self.fmu.freeFMUState)(state)

    def serialize(self, state: Any) -> bytes:
        return bytes((self.fmu.serializeFMUstate if self.version == 2 else self.fmu.serializeFMUState)(state))

    def deserialize(self, data: bytes) -> Any:
        return (self.fmu.deSerializeFMUstate if self.version == 2 else self.fmu.deserializeFMUState)(data)


def run_observer_open_loop(slave: Slave, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                           **params: Any) -> np.ndarray:
    """Feed a record to an instantiated FtoObserver: the estimate at every t[k] (inputs of t[k] set, then
    read before the step, as the reference reports it), [N, 2] N·m."""
    out = np.empty((len(t), 2))
    slave.initialize(float(t[0]), q=q[0], qd=qd[0], tau=tau[0], **params)
    for k in range(len(t)):
        if k > 0:
            slave.set(q=q[k], qd=qd[k], tau=tau[k])
        out[k] = slave.get("tau_ext")
        if k + 1 < len(t):
            slave.do_step(float(t[k]), float(t[k + 1] - t[k]))
    return out


def closed_loop(version: int, steps: int, dt: float = 1e-3, arm: dict[str, Any] | None = None,
                observer: dict[str, Any] | None = None, models: tuple[str, str] = ("TwoLinkArm", "FtoObserver")
                ) -> dict[str, np.ndarray]:
    """Plant → observer (default TwoLinkArm → FtoObserver) on the low-level API: plant outputs of t_k set as
    observer inputs, the estimate read at t_k, then both step. Returns t, q, qd, tau, tau_d, tau_ext
    ([steps, n])."""
    plant = Slave(models[0], version, "arm").instantiate()
    obs = Slave(models[1], version, "observer").instantiate()
    n = plant.size("q")
    rec = {k: np.empty((steps, n)) for k in ("q", "qd", "tau", "tau_d", "tau_ext")}
    try:
        plant.initialize(0.0, **(arm or {}))
        y = {k: plant.get(k) for k in ("q", "qd", "tau", "tau_d")}
        obs.initialize(0.0, q=y["q"], qd=y["qd"], tau=y["tau"], **(observer or {}))
        for k in range(steps):
            t = k * dt
            if k > 0:
                y = {key: plant.get(key) for key in ("q", "qd", "tau", "tau_d")}
                obs.set(q=y["q"], qd=y["qd"], tau=y["tau"])
            for key, val in y.items():
                rec[key][k] = val
            rec["tau_ext"][k] = obs.get("tau_ext")
            if k + 1 < steps:
                plant.do_step(t, dt)
                obs.do_step(t, dt)
    finally:
        plant.close()
        obs.close()
    rec["t"] = np.arange(steps) * dt
    return rec
