"""The hostile sessions of the robot FMUs (wrong calls and bad values, each refused with a logged message, then
ordinary steps), shared by their tests in this process and by the sanitizer tests' child processes under
libasan: this module imports only NumPy, fmpy (when a session runs) and :mod:`fmu_support`, so a child does
not import the test modules' pinocchio, analysis and CLI under the sanitizer's allocator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fmu_support import Slave

#: the robot observer FMU's ``observer`` enumeration, values 1, 2, … (test_robot_fmu's KINDS)
KINDS = ["GMO", "ESO", "FTO", "FTO_reduced", "FTO_basic", "NDOB", "STA"]


def refuser(slave: Slave):  # noqa: ANN201
    """A function calling ``fn(*args)`` that must fail with an error status and a logged message; it counts."""
    from fmpy.fmi1 import FMICallException

    count = [0]

    def refuse(fn, *args, **kwargs) -> None:  # noqa: ANN001, ANN002, ANN003
        before = len(slave.errors())
        try:
            fn(*args, **kwargs)
        except FMICallException:
            assert len(slave.errors()) > before, f"{getattr(fn, '__name__', fn)}{args} failed without a message"
            count[0] += 1
            return
        raise AssertionError(f"{getattr(fn, '__name__', fn)}{args} was accepted")

    return refuse, count


def hostile_session(path: str, version: int) -> int:
    """Wrong calls and bad values on a robot FMU: each an error status with a logged message, the instance still
    usable after reset; then 200 ordinary steps. Returns the number of refused calls (run under ASan too)."""
    slave = Slave("FtoObserver_panda", version, "hostile", path=Path(path)).instantiate()
    fmu, n = slave.fmu, 7
    refuse, refused = refuser(slave)

    try:
        refuse(fmu.doStep, 0.0, 1e-3)                        # before initialisation
        refuse(slave.set, observer=42)                       # no such observer
        refuse(slave.set, tau_ext=[1.0] * n)                 # an output
        refuse(slave.set, K1=[200.0] * (n - 1) + [-1.0])     # a gain must be > 0
        slave.enter_initialization(0.0)
        refuse(slave.set, q=[float("nan")] + [0.0] * (n - 1))
        refuse(slave.set, tau=[0.0] * (n - 1) + [float("inf")])
        fmu.exitInitializationMode()
        refuse(fmu.doStep, 0.0, 0.0)                         # h must be > 0
        refuse(fmu.doStep, 0.5, 1e-3)                        # not the FMU's time
        fmu.reset()
        slave.enter_initialization(0.0)
        slave.set(observer=1 + KINDS.index("NDOB"), q=[0.1] * n)  # velocity family, M⁻¹ every step
        fmu.exitInitializationMode()
        rng = np.random.default_rng(0)
        for k in range(200):
            slave.set(q=rng.uniform(-2.5, 2.5, n), qd=rng.normal(0, 1.0, n), tau=rng.normal(0, 5.0, n))
            fmu.doStep(k * 1e-3, 1e-3)
        fmu.terminate()
        refuse(fmu.doStep, 0.2, 1e-3)                        # after terminate
    finally:
        fmu.freeInstance()
    return refused[0]


def plant_hostile_session(path: str, version: int) -> int:
    """Wrong calls and bad values on Arm_panda: each an error status with a logged message and the instance
    usable after reset; then 200 ordinary steps with a state round trip. Returns the refused calls."""
    slave = Slave("Arm_panda", version, "hostile", path=Path(path)).instantiate()
    fmu = slave.fmu
    refuse, refused = refuser(slave)

    try:
        refuse(fmu.doStep, 0.0, 1e-3)                       # before initialisation
        refuse(slave.set, q=[0.0] * 7)                      # an output
        refuse(slave.set, controller=3)                     # 1 or 2
        refuse(slave.set, collision_body=[8, 0])            # the Panda has joints 1..7
        refuse(slave.set, bandwidth=-1.0)                   # must be > 0
        refuse(slave.set, collision_width=[0.05, 0.0])      # must be > 0
        refuse(slave.set, payload_mass=float("nan"))
        slave.enter_initialization(0.0)
        slave.set(bandwidth=1e200)                          # accepted by its bounds: > 0 …
        refuse(fmu.exitInitializationMode)                  # … but w² overflows: the first sample is not finite
        fmu.reset()
        slave.enter_initialization(0.0)
        fmu.exitInitializationMode()
        refuse(fmu.doStep, 0.0, 1.5e-3)                     # not a whole number of samples
        refuse(fmu.doStep, 0.0, 100.0)                      # more RK4 steps than one doStep may take
        refuse(fmu.doStep, 0.5, 1e-3)                       # not the FMU's time
        for k in range(100):
            fmu.doStep(k * 1e-3, 1e-3)
        state = slave.get_state()
        for k in range(100, 110):
            fmu.doStep(k * 1e-3, 1e-3)
        after = slave.get("tau")
        slave.set_state(slave.deserialize(slave.serialize(state)))
        for k in range(100, 110):
            fmu.doStep(k * 1e-3, 1e-3)
        assert np.array_equal(slave.get("tau"), after)      # a restored state replays its noise too
        slave.free_state(state)
        for k in range(110, 200):
            fmu.doStep(k * 1e-3, 1e-3)
        assert np.all(np.isfinite(slave.get("q"))) and np.abs(slave.get("tau_d")).max() == 0.0
        fmu.terminate()
        refuse(fmu.doStep, 0.2, 1e-3)                       # after terminate
    finally:
        fmu.freeInstance()
    return refused[0]
