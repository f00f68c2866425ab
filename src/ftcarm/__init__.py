"""ftcarm: fault-tolerant control of robot manipulators."""

from .arm import Arm, Joint, load_arm
from .errors import ConfigError, SimulationError

__all__ = ["Arm", "ConfigError", "Joint", "SimulationError", "load_arm"]
__version__ = "0.1.0"
