"""Robot models: the RobotModel protocol, the paper's planar arm, URDF robots through pinocchio."""

from .base import Friction, RigidBodyModel, RobotModel
from .planar2 import Planar2Link, Planar2Params

__all__ = ["Friction", "Planar2Link", "Planar2Params", "RigidBodyModel", "RobotModel"]
