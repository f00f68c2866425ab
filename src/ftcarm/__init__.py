"""ftcarm: fault-tolerant control of robot manipulators."""

from .arm import Arm, Joint
from .errors import ConfigError, SimulationError
from .loader import load_arm
from .scenario import Scenario, load_scenario
from .simulator import SimResult, simulate, simulate_batch

__all__ = [
    "Arm",
    "ConfigError",
    "Joint",
    "Scenario",
    "SimResult",
    "SimulationError",
    "load_arm",
    "load_scenario",
    "simulate",
    "simulate_batch",
]
__version__ = "0.1.0"
