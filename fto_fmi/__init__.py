"""fto-fmi: the finite-time disturbance observer (Cao, Gan & Dai 2019) for robot arms.

The public API: records (:class:`JointSamples`, :func:`open_log`), robots (:class:`Planar2Link`,
:class:`URDFRobot`, :func:`load_preset`), observers (:func:`make_observer`), the one estimation path
(:func:`estimate`, :class:`StreamingEstimator`), collision detection (:func:`detect`, :class:`Detector`),
the simulated arm's scenarios and the errors. Heavy optional parts (pinocchio, matplotlib, python-can) are
imported only where used.
"""

__version__ = "0.1.0"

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

__all__ = [
    "OBSERVERS", "CoreError", "Detector", "Estimates", "Friction", "FtoError", "JointSamples", "LogError",
    "ParameterError", "Planar2Link", "Planar2Params", "RobotModel", "SampleError", "StreamingEstimator",
    "URDFRobot", "__version__", "collision_scenario", "detect", "estimate", "get_scenario", "load_preset",
    "make_observer", "open_log", "paper_scenario",
]
