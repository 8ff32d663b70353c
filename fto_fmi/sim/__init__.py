"""Simulated arm: trajectory, plant, controller, disturbances, noise and named scenarios."""

from .arm import Noise, SimRun, simulate
from .controller import PID
from .disturbances import CollisionImpulse, Disturbances, PayloadChange, Ramp, Sine, Step
from .scenarios import PAPER_TABLE1, SCENARIOS, Scenario, collision_scenario, get_scenario, paper_scenario
from .trajectory import Quintic

__all__ = [
    "PAPER_TABLE1", "PID", "SCENARIOS", "CollisionImpulse", "Disturbances", "Noise", "PayloadChange",
    "Quintic", "Ramp", "Scenario", "SimRun", "Sine", "Step", "collision_scenario", "get_scenario",
    "paper_scenario", "simulate",
]
