"""fto-fmi: the finite-time disturbance observer (Cao, Gan & Dai 2019) for robot arms.

The public API: records (:class:`JointSamples`, :func:`open_log`), robots (:class:`Planar2Link`,
:class:`URDFRobot`, :func:`load_preset`), observers (:func:`make_observer`), the one estimation path
(:func:`estimate`, :class:`StreamingEstimator`), collision detection (:func:`detect`, :class:`Detector`),
the simulated arm's scenarios and the errors. Heavy optional parts (pinocchio, matplotlib, python-can) are
imported only where used.
"""

__version__ = "0.1.0"

from typing import TYPE_CHECKING, Any

#: Public name → the module that defines it; imported on first use (PEP 562), so a command that needs one
#: part (``sim-arm``, ``--help``) does not pay for the log readers, cantools and the rest at start.
_EXPORTS = {
    "Detector": "detect", "detect": "detect",
    "CoreError": "errors", "FtoError": "errors", "LogError": "errors", "ParameterError": "errors",
    "SampleError": "errors",
    "open_log": "logs",
    "OBSERVERS": "observers", "make_observer": "observers",
    "Estimates": "pipeline", "StreamingEstimator": "pipeline", "estimate": "pipeline",
    "Friction": "robots", "Planar2Link": "robots", "Planar2Params": "robots", "RobotModel": "robots",
    "load_preset": "robots.presets",
    "URDFRobot": "robots.urdf",
    "JointSamples": "samples",
    "collision_scenario": "sim", "get_scenario": "sim", "paper_scenario": "sim",
}

if TYPE_CHECKING:
    from .detect import Detector, detect
    from .errors import CoreError, FtoError, LogError, ParameterError, SampleError
    from .logs import open_log
    from .observers import OBSERVERS, make_observer
    from .pipeline import Estimates, StreamingEstimator, estimate
    from .robots import Friction, Planar2Link, Planar2Params, RobotModel
    from .robots.presets import load_preset
    from .robots.urdf import URDFRobot
    from .samples import JointSamples
    from .sim import collision_scenario, get_scenario, paper_scenario


def __getattr__(name: str) -> Any:
    """The public name ``name``, imported from its module on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'fto_fmi' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


__all__ = [
    "OBSERVERS", "CoreError", "Detector", "Estimates", "Friction", "FtoError", "JointSamples", "LogError",
    "ParameterError", "Planar2Link", "Planar2Params", "RobotModel", "SampleError", "StreamingEstimator",
    "URDFRobot", "__version__", "collision_scenario", "detect", "estimate", "get_scenario", "load_preset",
    "make_observer", "open_log", "paper_scenario",
]
